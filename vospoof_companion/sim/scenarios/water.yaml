name: water
description: "A clean flight across a 150 m wide lake: VO is blind over the water and must say so, not raise an alarm."
flight:
  legs: [[0.0, 900.0]]
ground:
  water: [[[-300.0, 350.0], [300.0, 350.0], [300.0, 500.0], [-300.0, 500.0]]]
