"""Execution: a tiny end-to-end run (demonstrate -> train -> execute), hybrid fallback, limits, reports."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from workbench.eval.paper_table import COLUMNS, PAPER_TABLE, format_table, write_table
from workbench.execution.loop import LoopConfig, run_episode


@pytest.fixture(scope="session")
def tiny_models(tmp_path_factory):
    """Two scripted demonstrations at s1 (low volume), a small DCAE and LSTM trained on them."""
    from learners.data import EpisodeFilter
    from learners.jobs import train_dcae_job, train_lstm_job
    from learners.train import DCAETrainConfig, LSTMTrainConfig
    from workbench.data.collection import collect, experiment_plan

    root = tmp_path_factory.mktemp("tiny")
    plan = [p for p in experiment_plan(1) if p.volume == "low" and p.bowl == "yellow"][:2]
    collect(plan, root / "demos.h5", workers=2)  # two cores: the fixture is the slowest setup in the suite
    everything = [EpisodeFilter()]
    train_dcae_job([root / "demos.h5"], everything, "rgb", root / "dcae.pt",
                   train_config=DCAETrainConfig(epochs=3, seed=0, progress=False, device="cpu"))
    train_lstm_job([root / "demos.h5"], everything, root / "dcae.pt", root / "lstm.pt",
                   train_config=LSTMTrainConfig(iterations=200, seed=0, progress=False, device="cpu"))
    return root, plan


def _run(policy_name, lstm, gate=None, executor=LoopConfig.executor, hooks=(), **cell):
    from workbench.execution.build import make_policy
    from workbench.sim.cell import CellConfig, ScoopCell

    with ScoopCell(CellConfig(**cell)) as c:
        policy = make_policy(policy_name, c.camera, None, lstm, gate=gate)
        try:
            return run_episode(c, policy, LoopConfig(max_seconds=13.0, executor=executor), hooks=hooks), c.slave
        finally:
            policy.close()


def test_tiny_end_to_end_learned_run_respects_the_limits(tiny_models):
    root, plan = tiny_models
    result, arm = _run("learned", root / "lstm.pt", bowl="yellow", volume="low", position="s1", seed=plan[0].seed)
    assert result.ticks_by_policy == {"learned": len(result.log)}
    assert result.duration > 10.0
    assert result.max_target_step <= arm.MAX_VELOCITY / 30.0 + 1e-9  # 180 deg/s at 30 Hz ticks
    targets = np.array([entry["target"] for entry in result.log])
    assert (targets >= arm.LOWER - 1e-9).all() and (targets <= arm.UPPER + 1e-9).all()
    # Latency is the policy's own time: every tick's share of the loop's wall time, and enough to run a DCAE and an
    # LSTM step (a timer around nothing reads microseconds), within the 10 Hz prediction period (real time).
    wall_ms = 1000 * result.duration / result.real_time_factor
    assert result.latency_ms["mean"] * len(result.log) <= wall_ms
    assert 0.1 < result.latency_ms["mean"] <= result.latency_ms["max"] and result.latency_ms["mean"] < 100.0


def test_the_force_calibration_of_teleoperated_data_is_on_the_contact_force(tiny_models):
    # What the hybrid's force check and the protective stop compare: the slave's contact force, recorded by the
    # teleoperation as obs/reflected_force; its largest is the demonstrations' largest recorded frame.
    from learners.checkpoint import load_lstm
    from learners.data import list_episodes, read_contact_force

    root, _ = tiny_models
    force = load_lstm(root / "lstm.pt").calibration.get("force")
    episodes = list_episodes([root / "demos.h5"])
    largest = max(float(np.linalg.norm(read_contact_force(e), axis=1).max()) for e in episodes)
    assert force.params == {"quantity": "contact_force"}
    assert force.maximum == pytest.approx(largest, rel=1e-6) and 0.5 < largest < 50.0


def test_hybrid_keeps_the_learned_policy_at_a_demonstrated_position(tiny_models):
    root, plan = tiny_models
    cell = dict(bowl="yellow", volume="low", position="s1", seed=plan[0].seed)
    result, _ = _run("hybrid", root / "lstm.pt", gate="placement", **cell)
    learned, _ = _run("learned", root / "lstm.pt", **cell)
    # The placement check keeps the learned policy at its own position, and through the bilateral executor the
    # tiny LSTM's scoop stays under the force check's limit (measured: peak 9 N against 22 N, no protective stop):
    # nothing hands over while it scoops, and the hybrid is the learned policy tick for tick. This tiny LSTM misses
    # (0 grains): the payload check weighs the empty spoon on the wrist F/T at the scoop's end (the F/T is
    # gravity-compensated: it reads the payload alone, here under 5 mN) and the planner scoops again, in the time
    # the loop adds for it. The force hand-over itself: test_hybrid.py; the placement one: the grid_9_0 test below.
    assert not learned.outcome.success and [s["kind"] for s in result.switches] == ["payload"], result.switches
    assert result.info["payload_n"] < 0.005 and "the planner scoops again" in result.switches[0]["reason"]
    assert result.safety["peak_force"] < result.info["force_limit"] and not result.safety["protective_stops"]
    # The learned run's last tick says done; there the hybrid lifts the spoon 5 cm, holds and weighs for 1 s (10
    # ticks), then hands over.
    learned_ticks = len(learned.log) - 1
    np.testing.assert_array_equal([e["target"] for e in result.log[:learned_ticks]],
                                  [e["target"] for e in learned.log[:learned_ticks]])
    phases = [e.get("phase") for e in result.log[learned_ticks:]]
    lifting = next(k for k, phase in enumerate(phases) if phase != "lift")  # (the planner's scoop ends in "lift" too)
    assert lifting > 0 and phases[:lifting + 10] == ["lift"] * lifting + ["weigh"] * 10, phases[:30]
    assert result.ticks_by_policy["learned"] == learned_ticks + lifting + 10 and result.ticks_by_policy["planner"] > 0
    # The planner's fresh scoop ran, past the loop's 13 s horizon (the retry's time). Its outcome is not asserted:
    # in the low barley the tiny LSTM's scoop dug through, it took 3 grains (measured, where weighed in place and
    # planned from there it took 8); on the grid LSTM's held-out failures the retry succeeds (docs/execution.md).
    assert result.duration > 13.0 and result.outcome.total == learned.outcome.total


def test_hybrid_with_the_confidence_gate_completes_the_scoop_at_a_demonstrated_position(tiny_models):
    # Known limit of tiny data: with one demonstration in the LSTM's feature bank and one held out to calibrate
    # it, feature_novelty climbs above 2x its threshold (measured: the hand-over at 5.9 s, before any force check
    # or protective stop could fire), so the planner scoops. The one hand-over is the confidence gate's, logged
    # with its signal, and the planner's scoop succeeds (measured: 8 grains).
    root, plan = tiny_models
    result, _ = _run("hybrid", root / "lstm.pt", bowl="yellow", volume="low", position="s1", seed=plan[0].seed)
    assert [s["kind"] for s in result.switches] == ["confidence"], result.switches
    switch = result.switches[0]
    assert switch["signal"] in switch["reason"] and "above 2x its threshold for 3 ticks" in switch["reason"]
    assert result.ticks_by_policy["learned"] > 0 and result.ticks_by_policy["planner"] > 0
    assert result.outcome.success


# With the confidence gate (the default: no placement check) the learned replay far from its demonstrations is
# handed over by a learned signal within the first ticks (measured: surprise, at 0.2 s), before the force check or
# a protective stop could; the placement and both gates hand over at the first tick, on the placement.
@pytest.mark.parametrize("gate,kind,reason", [
    ("placement", "placement", "from the nearest demonstrated position"),
    ("both", "placement", "from the nearest demonstrated position"),
    (None, "confidence", "above 2x its threshold for 3 ticks")])
def test_hybrid_falls_back_to_the_planner_far_from_every_demonstration(tiny_models, gate, kind, reason):
    root, _ = tiny_models
    result, _ = _run("hybrid", root / "lstm.pt", gate=gate, bowl="green", volume="high", grid_cell=(9, 0), seed=5)
    assert len(result.switches) == 1
    switch = result.switches[0]
    assert switch["from_policy"] == "learned" and switch["to_policy"] == "planner" and switch["kind"] == kind
    assert re.search(reason, switch["reason"]), switch["reason"]
    assert result.ticks_by_policy["planner"] > 0
    assert result.outcome.success  # the planner completes the scoop from where it took over
    assert np.hypot(*(np.array(result.info["estimate"]["xy"]) - np.array([0.59, -0.09]))) < 0.01


def test_a_case_filmed_is_the_same_run_as_the_case_unfilmed(tiny_models, tmp_path):
    # A seed and a case give one outcome with or without a camera (issue 32: the demo's video of its hybrid case
    # at grid_9_0 ended with 10 grains where its report had 8). The video's frames drew their depth noise from the
    # Kinect's generator, shifting the noise of every later capture: the planner, perceiving the bowl at the
    # hand-over, planned from another estimate (measured on this case before the fix, filmed at 15 frames/s: 21
    # grains unfilmed, 22 filmed; at this test's 5 frames/s the same grains from another estimate and other targets).
    from workbench.viz.cell_video import RunVideo

    root, _ = tiny_models
    cell = dict(bowl="green", volume="high", grid_cell=(9, 0), seed=5)
    unfilmed, _ = _run("hybrid", root / "lstm.pt", **cell)
    video = RunVideo(tmp_path / "case.mp4", fps=5)  # a frame every 0.2 s: one before the hand-over is enough
    try:
        filmed, _ = _run("hybrid", root / "lstm.pt", hooks=[video.on_tick], **cell)
    finally:
        video.close()
    assert video.writer.frames_written > 10 and filmed.switches and filmed.ticks_by_policy["planner"] > 0
    assert filmed.outcome == unfilmed.outcome and filmed.switches == unfilmed.switches
    assert filmed.info["estimate"] == unfilmed.info["estimate"]
    np.testing.assert_array_equal([e["target"] for e in filmed.log], [e["target"] for e in unfilmed.log])


def test_run_command_prints_the_outcome_and_writes_the_log(tiny_models, tmp_path, capsys):
    from workbench.cli import main

    root, _ = tiny_models
    log = tmp_path / "run.json"
    assert main(["run", "--policy", "planner", "--volume", "low", "--position", "s3", "--log", str(log)]) == 0
    text = capsys.readouterr().out
    assert "grains in the spoon" in text and "perceived bowl" in text
    data = json.loads(log.read_text())
    assert data["ticks_by_policy"]["planner"] > 0 and data["info"]["perception_error_m"] < 0.01
    assert main(["run", "--policy", "learned", "--volume", "low"]) == 2
    assert "--lstm" in capsys.readouterr().err


def test_table_writer_has_the_papers_layout(tmp_path):
    learned = {key: (3, 5) for key in PAPER_TABLE}
    learned[("s4", "A1A4_s1s4")] = (2, 5)
    path = write_table({"learned": learned, "hybrid": dict(learned)}, tmp_path / "table.md", notes=["n"])
    text = path.read_text()
    header = "| paper | " + " | ".join(COLUMNS) + " |"
    assert header in text
    rows = format_table(learned, "learned")
    assert rows[2].startswith("| position s1 |") and rows[3].startswith("| position s4 |")
    s1 = rows[2].split("|")[2:-1]
    assert [c.strip()[0] for c in s1] == ["○", "○", "–", "○", "–", "○"]
    s4 = rows[3].split("|")[2:-1]
    assert [c.strip()[0] for c in s4] == ["–", "○", "○", "–", "○", "×"]
    assert "○ 3/5 (60 %, 23–88 %)" in rows[2] and "× 2/5 (40 %, 12–77 %)" in rows[3]
    assert text.count("## ") == 4 and "## Mixed" not in text  # paper, learned, hybrid, notes


def test_cells_are_counted_per_row_set_row_and_column():
    from workbench.eval.paper_table import count_cells

    trials = [{"row_set": "learned", "row": "s1", "column": "A1_s1", "success": ok} for ok in (True, False, True)]
    trials.append({"row_set": "mixed", "row": "s4", "column": "A4_s4", "success": False})
    assert count_cells(trials) == {"learned": {("s1", "A1_s1"): (2, 3)}, "mixed": {("s4", "A4_s4"): (0, 1)}}


def test_report_and_heatmap_from_results(tmp_path):
    from workbench.eval.evaluation import write_report

    rows = [{"policy": p, "position": pos, "trial": 0, "success": ok, "grains": 9 if ok else 1, "duration": 10.0,
             "learned_share": 1.0 if p == "learned" else 0.3, "fallbacks": 0 if p == "learned" else 1,
             "switches": []}
            for p in ("learned", "hybrid") for pos, ok in (("s1", True), ("grid_9_0", p == "hybrid"))]
    summary = write_report(rows, tmp_path)
    assert summary["hybrid"]["all"]["success_rate"] == 1.0
    assert summary["learned"]["all"]["success_rate"] == 0.5
    _assert_heatmap_cell_colours(tmp_path / "heatmap.png")
    assert "| hybrid | **all** | 2 | 2/2 = 100 % | 34–100 % |" in (tmp_path / "report.md").read_text()


def _assert_heatmap_cell_colours(path):
    """Panels in policy order (hybrid, learned) left of the colour bar: grid_9_0 (the bottom-right cell) is the
    colour map's green (success 1) in the hybrid's panel and its red (0) in the learned one's; no other cell ran."""
    import imageio.v3 as iio
    from matplotlib import colormaps

    image = iio.imread(path)[..., :3].astype(int)
    height, width, _ = image.shape
    panels = {"hybrid": image[:, : width // 2], "learned": image[:, width // 2: int(0.9 * width)]}
    for rate, policy, other in ((1.0, "hybrid", "learned"), (0.0, "learned", "hybrid")):
        colour = np.array(colormaps["RdYlGn"](rate)[:3]) * 255
        here = np.abs(panels[policy] - colour).max(axis=-1) <= 3
        assert here.sum() > 500, f"no {rate:.0%} cell in the {policy} panel"
        rows, cols = np.nonzero(here)
        assert rows.min() > height / 2 and cols.min() > panels[policy].shape[1] / 2  # the bottom-right corner
        assert not (np.abs(panels[other] - colour).max(axis=-1) <= 3).any()


def test_through_the_bilateral_executor_a_learned_dip_onto_the_bowl_wall_stays_under_the_limit(tiny_models):
    # The same dip as below, the target pushed by the demonstrator's bounded hand: the rim pushes back and the
    # reflected force stops the master before the slave presses anywhere near the limit.
    root, plan = tiny_models
    result, _ = _run("learned", root / "lstm.pt", bowl="yellow", volume="low", bowl_xy=(0.42, 0.0), seed=plan[0].seed)
    safety = result.safety
    assert not safety["protective_stops"] and safety["peak_force"] < 0.8 * safety["force_limit"], safety


def test_a_learned_policy_driving_into_the_bowl_wall_is_protectively_stopped(tiny_models):
    # Taught at s1, with the bowl 8 cm nearer the robot the replayed dip lands on the rim through the stiff servo:
    # 170-268 N peak over seeds 1-3, the stop firing in each (7 cm nearer is on the edge: 134-207 N, half of them
    # under the limit).
    root, plan = tiny_models
    result, _ = _run("learned", root / "lstm.pt", bowl="yellow", volume="low", bowl_xy=(0.42, 0.0), seed=plan[0].seed,
                     executor="servo")
    safety = result.safety
    assert safety["protective_stops"], "the replay pressed into the rim without a protective stop"
    tick = 1.0 / LoopConfig().tick_hz
    assert safety["time_above_limit"] <= tick * len(safety["protective_stops"]) + 1e-9  # one tick per stop at most
    # The filtered force overshoots the limit within the tick it trips in (at most 268 N measured), far below what
    # an unstopped replay presses with (564 N at 7 cm, force_limit=1e6).
    assert safety["peak_force"] < 400.0
    assert not result.outcome.success or not safety["stopped"]  # a run ended by a stop is scored a failure


def _trial(row_set, column, row, seed, success, grains):
    return {"row_set": row_set, "column": column, "modality": "rgb", "row": row, "position": row, "policy": row_set,
            "bowl": "yellow", "volume": "high", "seed": seed, "success": success, "grains": grains,
            "learned_share": 1.0, "fallbacks": 0}


def test_paper_outputs_and_the_check_against_committed_results(tmp_path):
    from workbench.eval.paper import PaperReproduction, Scale

    trials = [_trial("learned", "A1_s1", "s1", 77 + 1000 * k, k != 1, 9 if k != 1 else 0) for k in range(3)]
    trials.append(_trial("mixed", "A4_s4", "s4", 77, False, 2))
    run = PaperReproduction(tmp_path / "run", Scale.named("small"), seed=0)
    table = run.write_outputs(trials)
    text = table.read_text()
    assert "○ 2/3 (67 %" in text and "## Mixed" in text and "## Hybrid" not in text
    # The notes name what every row departs from the paper by; the paper's LSTM keeps the paper's heading.
    assert "departures from the paper, every row" in text and "the LSTM is the paper's LSTM-RNN;" in text
    # _trial's rows carry no executor: trials from before the bilateral executor, through the stiff servo.
    assert "as in the paper, the slave's stiff joint servo steps to each predicted target (executor servo" in text
    assert "## Learned (DCAE + LSTM-RNN), the paper's method" in text
    trials = [{**t, "executor": "bilateral"} for t in trials]
    clocked = PaperReproduction(tmp_path / "clocked", Scale.named("small"), seed=0, phase=True).write_outputs(trials)
    text = clocked.read_text()
    assert "## Learned (DCAE + LSTM-RNN with a clock), departing from the paper's method" in text
    assert "the LSTM is the paper's LSTM-RNN with a clock, the steps since the scoop began, as an input" in text
    assert "bilateral controller every physics step, as the demonstrations were made (executor bilateral" in text
    assert "why ×" not in text  # no learned × cell yet (the mixed one is not the learned row's)
    # A learned × cell says what its failures measured.
    failing = [{**_trial("learned", "A4_s4", "s4", 77 + 1000 * k, False, k), "volume": "low", "peak_force": 0.46,
                "protective_stops": k} for k in range(2)]
    why = PaperReproduction(tmp_path / "why", Scale.named("small"), seed=0).write_outputs(trials + failing).read_text()
    assert ("why × (learned, A4_s4 at s4, 0/2), measured: yellow/low 0 grains, peak 0.5 N; yellow/low 1 grains, "
            "peak 0.5 N, 1 protective stop (2 of 2 failures at low volume)") in why
    prov = json.loads((tmp_path / "run" / "provenance.json").read_text())
    assert prov["settings"] == run.settings() and prov["sessions"][0]["command"]
    # A committed copy of the same settings: identical trials reproduce; a changed grain count is named.
    committed = tmp_path / "committed"
    committed.mkdir()
    (committed / "provenance.json").write_text(json.dumps(prov))
    (committed / "results.json").write_text(json.dumps(trials))
    assert run.check_against_committed(trials, committed) == []
    changed = [dict(t) for t in trials]
    changed[0]["grains"] = 3
    differ = run.check_against_committed(changed, committed)
    assert len(differ) == 1 and "committed 9 grains (success), now 3" in differ[0]
    assert json.loads((tmp_path / "run" / "reproduces.json").read_text())["differences"] == differ
    # Another scale's committed results are not compared.
    other = PaperReproduction(tmp_path / "run2", Scale.named("paper"), seed=0)
    assert other.check_against_committed(changed, committed) == []


def test_the_loop_renders_only_the_crops_a_policy_reads(tiny_models):
    """The planner perceives once, before it plans; the learned policy reads every crop."""
    from workbench.execution.build import make_policy
    from workbench.sim.cell import CellConfig, ScoopCell

    root, plan = tiny_models
    for name, gate, where in (("hybrid", "placement", {"grid_cell": (9, 0)}), ("learned", None, {"position": "s1"})):
        with ScoopCell(CellConfig(bowl="yellow", volume="low", seed=plan[0].seed, **where)) as cell:
            captures = []

            def counted(*args, _capture=cell.camera.capture, _captures=captures, **kwargs):
                _captures.append(1)
                return _capture(*args, **kwargs)

            cell.camera.capture = counted
            policy = make_policy(name, cell.camera, None, root / "lstm.pt", gate=gate)
            result = run_episode(cell, policy, LoopConfig(max_seconds=1.5))
            policy.close()
        ticks = sum(result.ticks_by_policy.values())
        assert ticks >= 14, (name, result.ticks_by_policy, result.safety["protective_stops"])
        # hybrid: the placement rule hands over at the first tick, whose crop the planner plans from
        assert len(captures) == (1 if name == "hybrid" else ticks), (name, len(captures), ticks)


def test_mc_dropout_runs_in_the_loop_only_for_a_gate_that_watches_it(tiny_models, tmp_path):
    import json
    import shutil

    from learners.checkpoint import read_checkpoint
    from workbench.execution.build import make_policy
    from workbench.execution.gate import settings_path

    root, _ = tiny_models
    lstm = tmp_path / "lstm.pt"  # a copy: the gate file lands beside it, not beside the fixture's
    shutil.copy(root / "lstm.pt", lstm)
    samples = lambda policy: policy.learned.predictor.mc_samples  # noqa: E731
    assert samples(make_policy("hybrid", None, None, lstm)) == 0  # no gate file: every emitted signal, MC off
    assert make_policy("learned", None, None, lstm).predictor.mc_samples == 0
    for signals, expected in ((["novelty"], 0), (["surprise", "mc_variance"], 8)):
        settings_path(lstm).write_text(json.dumps({
            "format": "scoop-workbench/gate", "lstm_fingerprint": read_checkpoint(lstm, "lstm")["fingerprint"],
            "margin": 1.5, "persistence": 1, "signals": signals, "validation": {"positions": ["grid4x4_0_0"]}}))
        assert samples(make_policy("hybrid", None, None, lstm)) == expected, signals


def test_replaying_the_recorded_demonstrations_reproduces_them(tiny_models, tmp_path):
    # robomimic's playback check: each successful demonstration, played open loop in its own world through the
    # default (bilateral) executor, succeeds again with its grains within 20 %. Through the stiff servo stepped at
    # 30 Hz the same motions shook the barley out (2 of 4 on the demo's data, 3-5 grains against 22-37).
    from workbench.eval.replay import replay_episodes, summarize

    root, _ = tiny_models
    rows = replay_episodes([root / "demos.h5"], tmp_path / "replay", workers=2)
    assert rows and all(r["recorded_grains"] >= 5 for r in rows)
    summary = summarize(rows)["all"]
    assert summary["success"] == summary["n"] and summary["grains_within_20pct"] == summary["n"], rows
    assert summary["protective_stops"] == 0
    # Resumed: the finished cases are kept, not run again.
    again = replay_episodes([root / "demos.h5"], tmp_path / "replay", workers=1)
    assert [r["grains"] for r in again] == [r["grains"] for r in rows]


def test_replay_refuses_what_holds_no_timed_motion(tmp_path):
    from learners.synthetic import write_episodes
    from workbench.errors import UserError
    from workbench.execution.replay import load_recorded_motion

    planned = write_episodes(tmp_path / "planned.h5", [{"frames": 5, "source": "planner"}])
    with pytest.raises(UserError, match="planner episode.*no motion to replay"):
        load_recorded_motion(planned, 0)
    with pytest.raises(UserError, match="has no episode 3"):
        load_recorded_motion(planned, 3)


def test_a_force_aware_lstm_reads_and_predicts_the_contact_force_and_the_hand_pushes_against_it(tiny_models, tmp_path):
    from learners.checkpoint import load_lstm
    from learners.data import EpisodeFilter
    from learners.jobs import train_lstm_job
    from learners.lstm import LSTMConfig
    from learners.predictor import load_predictor
    from learners.train import LSTMTrainConfig
    from workbench.errors import UserError
    from workbench.execution.learned import LearnedPolicy
    from workbench.execution.policy import Observation
    from workbench.sim.cell import CellConfig, ScoopCell

    root, plan = tiny_models
    out = tmp_path / "lstm_force.pt"
    train_lstm_job([root / "demos.h5"], [EpisodeFilter()], root / "dcae.pt", out,
                   model_config=LSTMConfig(force_dim=3),
                   train_config=LSTMTrainConfig(iterations=60, seed=0, progress=False, device="cpu", ensemble=1))
    assert load_lstm(out).config.input_dim == 10 + 6 + 3
    predictor = load_predictor(out)
    with ScoopCell(CellConfig(bowl="yellow", volume="low", position="s1", seed=plan[0].seed)) as cell:
        sensed = cell.sense()
        with pytest.raises(UserError, match="force-aware.*reflected_force"):
            predictor.step({k: v for k, v in sensed.items()})
        policy = LearnedPolicy(predictor)
        policy.reset()
        action = policy.act(Observation(t=0.0, **sensed, contact_force=np.zeros(3)))
        assert action.contact_force.shape == (3,) and np.isfinite(action.contact_force).all()
        # Its surprise at the contact: |the force it predicted for this step - the one sensed|, in newtons.
        pressed = np.array([0.0, 0.0, 9.0])
        second = policy.act(Observation(t=0.1, **sensed, contact_force=pressed))
        assert np.isclose(second.info["signals"]["force_surprise"], np.linalg.norm(action.contact_force - pressed))
        # Through the bilateral executor the hand pushes against the predicted force: a whole short run goes.
        result = run_episode(cell, LearnedPolicy(load_predictor(out), horizon_s=1.0), LoopConfig(max_seconds=1.0))
        assert result.duration >= 1.0 and not result.safety["stopped"]


def test_the_target_hand_pushes_against_the_expected_contact_force():
    from workbench.teleop.devices import HandGains, OperatorView
    from workbench.teleop.follower import TargetHand

    class _Kinematics:  # the spoon's pose for a joint target: here the identity, the spoon at the origin
        def tcp_matrix_at(self, q):
            return np.eye(4)

    hand = TargetHand(_Kinematics(), dt=1 / 240, gains=HandGains())
    view = OperatorView(t=0.0, tcp_pose=np.eye(4), tcp_velocity=np.zeros(6), reflected_wrench=np.zeros(6),
                        bowl_xy=(0.5, 0.0))
    hand.aim(np.zeros(6))
    assert np.allclose(hand.read(view).wrench, 0.0)  # at the target, nothing expected: no push
    hand.expect(np.array([0.0, 0.0, 8.0]))  # the bowl's floor is expected to push up 8 N
    np.testing.assert_allclose(hand.read(view).wrench[:3], [0.0, 0.0, -8.0])  # so the hand pushes down 8 N
    hand.expect(np.array([0.0, 0.0, 80.0]))
    assert np.linalg.norm(hand.read(view).wrench[:3]) == pytest.approx(HandGains().max_force)  # bounded, as a hand


def test_the_paper_reproduction_with_other_lstms_is_its_own_setting(tmp_path):
    from workbench.errors import UserError
    from workbench.eval.paper import PaperReproduction, Scale

    paper = PaperReproduction(tmp_path / "paper", Scale.named("small"))
    assert "lstm" not in paper.settings()  # the paper's LSTMs: the settings of every folder made before the option
    forced = PaperReproduction(tmp_path / "forced", Scale.named("small"), force=True)
    assert forced.settings()["lstm"] == "force-aware"
    with pytest.raises(UserError):  # a folder made with the paper's LSTMs is not continued with force-aware ones
        PaperReproduction(tmp_path / "paper", Scale.named("small"), force=True)
    clocked = PaperReproduction(tmp_path / "clocked", Scale.named("small"), force=True, phase=True)
    assert clocked.settings()["lstm"] == "force-aware+phase"
    with pytest.raises(UserError):
        PaperReproduction(tmp_path / "clocked", Scale.named("small"), phase=True)


def test_a_trained_lstm_is_judged_in_closed_loop_beside_its_one_step_error(tiny_models, tmp_path):
    import shutil

    from workbench.eval.closed_loop import closed_loop_folder, closed_loop_success, format_summary

    root, _ = tiny_models
    lstm = tmp_path / "lstm.pt"
    shutil.copy(root / "lstm.pt", lstm)
    shutil.copy(root / "dcae.pt", tmp_path / "dcae.pt")  # found beside the LSTM, as after committing the two
    summary = closed_loop_success(lstm, seeds=1)
    assert summary["closed_loop"]["n"] == 1 and list(summary["by_position"]) == ["s1"]
    assert summary["one_step_joint_mae_rad"] > 0
    assert json.loads((closed_loop_folder(lstm) / "closed_loop.json").read_text()) == summary
    assert "closed loop: " in format_summary(summary) and "one-step joint error" in format_summary(summary)


def test_a_learner_selected_where_its_checkpoint_lacks_the_inputs_is_refused_in_one_line(tiny_models, tmp_path, capsys):
    from learners.data import EpisodeFilter
    from learners.jobs import train_lstm_job
    from learners.lstm import LSTMConfig
    from learners.train import LSTMTrainConfig
    from workbench.cli import main
    from workbench.cli.learner_options import check_learner

    root, _ = tiny_models
    force_out = tmp_path / "lstm_force_out.pt"
    train_lstm_job([root / "demos.h5"], [EpisodeFilter()], root / "dcae.pt", force_out,
                   model_config=LSTMConfig(force_dim=3, force_input=False, phase_input=True),
                   train_config=LSTMTrainConfig(iterations=20, seed=0, progress=False, device="cpu", ensemble=1))
    check_learner("force-aware", force_out)  # what it is: accepted
    check_learner("paper", root / "lstm.pt")
    for command in (["run", "--policy", "learned", "--position", "s1", "--log", str(tmp_path / "r.json")],
                    ["compare", "--policies", "learned", "--positions", "s1", "--seeds", "1",
                     "--out", str(tmp_path / "cmp")]):
        assert main([*command, "--lstm", str(root / "lstm.pt"), "--learner", "force-aware"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1, err
        assert "is a paper LSTM" in err and "train lstm --force" in err
    assert main(["run", "--policy", "learned", "--position", "s1", "--lstm", str(force_out), "--learner", "paper",
                 "--log", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err
    assert "force-aware LSTM (the paper's LSTM with the contact force predicted, not read, a clock)" in err
    assert not (tmp_path / "cmp").exists() and not (tmp_path / "r.json").exists()  # refused before any work


def test_the_policies_of_a_cell_forked_from_one_settle_give_the_rows_of_a_cell_each(tiny_models, tmp_path):
    # run_cases settles a position and seed's cell once and forks each policy's scoop from it
    # (evaluation.run_case_group); a cell built and settled for every case must give the same rows bit for bit.
    from workbench.eval.evaluation import can_share_cells, cell_groups, make_cases, run_cases

    if not can_share_cells():
        pytest.skip("cells are forked on Linux only")
    root, _ = tiny_models
    cases = make_cases(["learned", "planner"], ["grid_2_7"], 1)
    assert [len(g) for g in cell_groups(cases)] == [2]
    wall_clock = ("latency_ms", "real_time_factor")
    rows = {}
    for shared in (True, False):
        out = tmp_path / ("shared" if shared else "per_case")
        rows[shared] = [{k: v for k, v in row.items() if k not in wall_clock}
                        for row in run_cases(cases, out, None, root / "lstm.pt", horizon_s=3.0, share_cells=shared)]
    assert [r["policy"] for r in rows[True]] == ["learned", "planner"]
    assert rows[True] == rows[False]
