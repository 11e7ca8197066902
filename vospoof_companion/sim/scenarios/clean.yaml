name: clean
description: A straight 1.4 km line at 100 m, 10 m/s, no attack.
