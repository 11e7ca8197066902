"""The operating-characteristic campaign (benchmarks/campaign.py): a tiny one, in this process, end to
end, resumed without flying its finished flights again; and the spoof model's jump and drift."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from vospoof_companion.bench.campaign import FlightResult, Plan, first_departure, scenario
from vospoof_companion.sim.point_flight import NoiseModel, keyframes_from_motion
from vospoof_companion.sim.scenario import load_scenario, spoofed_track

ROOT = Path(__file__).resolve().parents[1]


def campaign_module():
    spec = importlib.util.spec_from_file_location("campaign", ROOT / "benchmarks" / "campaign.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


TINY = [
    "--hours",
    "0.01",
    "--clean-minutes",
    "1",
    "--attacks",
    "1",
    "--families",
    "jump",
    "--video-share",
    "0",
    "--workers",
    "0",
]


def test_a_tiny_campaign_runs_end_to_end_and_resumes_without_flying_again(tmp_path, capsys):
    campaign = campaign_module()
    out, doc = tmp_path / "out", tmp_path / "curve.md"
    fig = campaign.main([*TINY, "--out", str(out), "--doc", str(doc)])
    lines = (out / "results.jsonl").read_text().splitlines()
    results = [FlightResult.from_json(json.loads(line)) for line in lines]
    # 36 s of clean point flights (one of a minute) and a flight per jump size, judged under both configs
    assert len(results) == 6 and sum(r.attack is None for r in results) == 1
    assert all(not r.error and set(r.judgements) == {"defaults", "paper"} for r in results)
    assert fig["flights"] == 6 and fig["clean_hours"] > 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == fig
    text = doc.read_text()
    assert "false declarations" in text and "### jump" in text
    assert (tmp_path / "curve" / "clean_cusums.png").stat().st_size > 0
    assert (tmp_path / "curve" / "jump.png").stat().st_size > 0
    # a 100 m jump is declared, the clean flight is not
    big = next(r for r in results if r.attack is not None and r.attack.size == 100.0)
    assert big.judgements["defaults"].delay_s is not None
    # --report-only flies nothing and reports the same
    again_fig = campaign.main([*TINY, "--out", str(out), "--report-only"])
    assert {k: v for k, v in again_fig.items() if k != "seconds"} == {
        k: v for k, v in fig.items() if k != "seconds"
    }
    # again: nothing flown, the same results; a flight lost from the file (a torn last line) is flown again
    plan = Plan(0.01, 1, 0.0, 1, clean_point_s=60.0, families=("jump",))
    again, flown = campaign.run_campaign(plan, out, workers=0, say=lambda *_: None)
    assert flown == 0 and by_id(again) == by_id(results)
    (out / "results.jsonl").write_text("\n".join(lines[:-1]) + "\n" + lines[-1][:20])
    again, flown = campaign.run_campaign(plan, out, workers=0, say=lambda *_: None)
    assert flown == 1 and by_id(again) == by_id(results)  # the same flight, flown the same way
    assert len((out / "results.jsonl").read_text().splitlines()) == 7  # the torn line, and its flight


def by_id(results):
    """The results without the CPU time each took (a flight flown again takes its own)."""
    return {r.flight_id: dataclasses.replace(r, cpu_s=0.0) for r in results}


def test_a_larger_campaign_holds_the_smaller_ones_flights():
    small = Plan(2.0, 1, 0.2, 7).flights("/w", ())
    large = Plan(4.0, 2, 0.2, 7).flights("/w", ())
    by_id = {f.flight_id: f for f in large}
    assert all(by_id[f.flight_id] == f for f in small if f.attack is None)
    assert len(large) > len(small)


def test_the_poisson_bound_is_three_over_the_hours_at_zero_events():
    campaign = campaign_module()
    assert campaign.poisson_upper(0, 50.0) == pytest.approx(2.9957 / 50.0, rel=1e-3)
    assert campaign.poisson_upper(1, 1.0) == pytest.approx(4.7439, rel=1e-3)
    # many events: above the rate seen (exp(-lambda) alone would underflow to 0)
    assert 930 / 63.8 < campaign.poisson_upper(930, 63.8) < 1.1 * 930 / 63.8


def test_a_jump_and_a_drift_move_the_gps_track_from_the_onset_on():
    t = np.arange(0.0, 20.0, 0.1)
    east, north = np.zeros_like(t), 10.0 * t  # north at 10 m/s
    sc = load_scenario("clean", {"spoof.onset_s": 10.0, "spoof.jump_m": 50.0, "spoof.drift_mps": 2.0})
    e, n = spoofed_track(t, east, north, sc["spoof"], 0.0)
    before, after = t < 10.0, t >= 10.0
    assert np.allclose(e[before], 0.0) and np.allclose(n, north)
    assert np.allclose(e[after], 50.0 + 2.0 * (t[after] - 10.0))  # bearing 90: east


def test_why_re_flies_a_point_flight_with_each_part_of_its_error_left_out(capsys):
    campaign = campaign_module()
    fig = campaign.main([*TINY, "--why", "clean-point-00000"])
    variants = fig["clean-point-00000"]
    assert set(variants) >= {"as flown", "no Gauss-Markov GPS error", "no error at all"}
    assert variants["no error at all"] == 0  # the simulated flight itself is clean
    assert "clean-point-00000 (" in capsys.readouterr().out


def test_flights_flies_named_flights_of_the_plan_and_prints_their_declarations(tmp_path, capsys):
    campaign = campaign_module()
    ids = ["clean-point-00000", "jump-100-point-000"]
    fig = campaign.main([*TINY, "--out", str(tmp_path), "--flights", *ids])
    assert set(fig) == set(ids) and fig["clean-point-00000"]["defaults"]["early"] == 0
    assert fig["jump-100-point-000"]["defaults"]["delay_s"] is not None  # a 100 m jump: declared
    out = capsys.readouterr().out
    assert "clean-point-00000 (" in out and "after the onset" in out
    assert not (tmp_path / "results.jsonl").exists()  # nothing written to --out's results
    with pytest.raises(SystemExit, match="not in this plan"):
        campaign.main([*TINY, "--flights", "clean-video-09999"])


def test_a_flight_that_could_not_be_flown_is_listed_not_counted(tmp_path):
    campaign = campaign_module()
    plan = Plan(0.01, 1, 0.0, 1, clean_point_s=60.0, families=("jump",))
    flights = plan.flights(str(tmp_path), campaign.CONFIGS)
    lost = [f.failed("replay: nothing was judged", ran=True) for f in flights]  # no judgements at all
    text, fig = campaign.report(lost, plan, "python benchmarks/campaign.py", None)
    assert fig["errors"] == len(flights) and fig["clean_hours"] == 0
    assert "nothing was judged" in text


def test_a_turning_spoofs_gps_departs_at_the_first_bend_after_its_onset_a_jumps_at_once():
    """On a corridor the turning spoof's GPS is exactly true along the straight it starts on (a turn
    ratio changes nothing there): the campaign reports the onset error from that first departure too."""
    flights = {f.flight_id: f for f in Plan(45, 6, 0.2, 1).flights("", ())}
    for fid, lo, hi in (("turn-0.8-point-002", 1.0, 30.0), ("jump-10-point-002", 0.0, 0.1)):
        f = flights[fid]
        assert f.attack is not None
        sc = scenario(f)
        onset = float(sc["start_unix_s"]) + f.attack.onset_s
        departed = first_departure(sc)
        assert departed is not None and lo <= departed - onset <= hi
        kfs = [k for k in keyframes_from_motion(sc, NoiseModel.none(), seed=1) if k.gps is not None]
        clean = keyframes_from_motion(
            {**sc, "spoof": {**sc["spoof"], "onset_s": None}}, NoiseModel.none(), seed=1
        )
        for k, c in zip(kfs, clean, strict=True):  # the GPS is the truth until it departs
            assert c.gps is not None and k.gps is not None
            if k.time_s < departed:
                assert (k.gps.lat_deg, k.gps.lon_deg) == pytest.approx(
                    (c.gps.lat_deg, c.gps.lon_deg), abs=1e-9
                )
