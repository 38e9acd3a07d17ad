"""The README's result sections are what `python tools/readme.py` writes from docs/results/ (issue 16, item 2).

Results are never typed into the README: the marked sections are regenerated from committed result files, and
this test fails when they differ. The copying half (`--from DIR`) is checked on a small stand-in demo folder.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tool():
    spec = importlib.util.spec_from_file_location("readme_tool", ROOT / "tools" / "readme.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_readme_result_sections_are_regenerated_not_typed(tool):
    text = (ROOT / "README.md").read_text()
    assert {"demo", "paper-small", "paper", "compare"} <= {m["name"] for m in tool.MARK.finditer(text)}
    stale = tool.stale_sections(text)
    assert not stale, f"README.md sections {stale} differ from docs/results/: run `python tools/readme.py`"


def test_the_stale_typed_demo_figures_are_gone(tool):
    text = (ROOT / "README.md").read_text()
    for typed in ("516 s", "about 9 minutes", "| hybrid | s2, grid_9_0 | 100 % | 9, 5 |", "took 37 min"):
        assert typed not in text


def _demo_folder(run: Path) -> Path:
    """A finished demo's layout with small stand-in files, a big figure, a checkpoint and a video."""
    (run / "compare").mkdir(parents=True)
    (run / "dcae_eval").mkdir()
    (run / "README.md").write_text("# Scoop Workbench demo\n\nFinished in 174 s.\n")
    (run / "compare" / "report.md").write_text("# Demo: learned vs hybrid execution\n")
    rows = [{"policy": p, "position": pos, "trial": 0, "bowl": "yellow", "volume": "high", "seed": k,
             "success": ok, "grains": g, "learned_share": share, "fallbacks": fb, "peak_force": 12.0}
            for k, (p, pos, ok, g, share, fb) in enumerate([("learned", "s1", True, 34, 1.0, 0),
                                                            ("hybrid", "grid_9_0", True, 9, 0.0, 1)])]
    summary = {r["policy"]: {"all": {"success_rate": 1.0, "grains": float(r["grains"]), "learned_share":
                                     r["learned_share"], "fallbacks": r["fallbacks"], "peak_force": 12.0}}
               for r in rows}
    (run / "compare" / "results.json").write_text(json.dumps({"summary": summary, "cases": rows}))
    (run / "dcae_eval" / "dcae_eval.json").write_text("{}")
    (run / "dcae_loss.png").write_bytes(b"\x89PNG small")
    (run / "dcae_reconstruction.png").write_bytes(b"\x89PNG" + bytes(400_000))
    (run / "dcae.pt").write_bytes(b"checkpoint")
    (run / "demos.h5").write_bytes(b"episodes")
    (run / "learned_s1.mp4").write_bytes(b"video")
    (run / "provenance.json").write_text(json.dumps({"sessions": [
        {"command": "workbench demo --out runs/demo", "seconds": 174.2, "finished": "2026-12-15T09:14:00+0000",
         "cpu_cores": 2, "commit": "d94aebdf070cd26df6afee8f698c2ec402fca5b2", "dirty": False},
        {"command": "workbench demo --out runs/demo", "seconds": 2.0, "commit": "d94aebd", "dirty": False}]}))
    return run


def test_from_copies_the_small_files_with_provenance_and_the_section_shows_them(tool, tmp_path):
    run = _demo_folder(tmp_path / "runs" / "demo")
    dest = tool.copy_run(run, results=tmp_path / "docs" / "results")
    files = sorted(p.relative_to(dest).as_posix() for p in dest.rglob("*") if p.is_file())
    assert files == ["README.md", "compare/report.md", "compare/results.json", "dcae_eval/dcae_eval.json",
                     "dcae_loss.png", "provenance.json"]  # no checkpoint, episodes, video or big figure
    prov = json.loads((dest / "provenance.json").read_text())
    assert prov["copied_from"] == str(run) and prov["skipped"][0].startswith("dcae_reconstruction.png")
    section = tool.demo_section(dest, root=tmp_path)
    prose = " ".join(section.split("\n\n")[0].split())  # the paragraph is wrapped
    assert "`workbench demo --out runs/demo` at commit d94aebd (2026-12-15), 176 s over 2 sessions" in prose
    assert "| learned | s1 | yellow/high, 0 | yes | 34 | 100 % | 0 | 12 |" in section
    assert "| hybrid | **all** | | 100 % | 9.0 | 0 % | 1 | 12 |" in section


@pytest.mark.parametrize("folder", ["paper", "paper_small"])
def test_a_committed_paper_table_is_the_one_its_committed_trials_give(folder, tmp_path):
    """table.md is regenerated from results.json (one row per trial) with the committed settings: neither is
    edited by hand, and they come from one run. (The trials themselves are checked by the run: a rerun of the
    same settings compares every trial with these files, `PaperReproduction.check_against_committed`.)"""

    from workbench.eval.paper import PaperReproduction, Scale

    committed = ROOT / "docs" / "results" / folder
    if not (committed / "results.json").is_file():
        pytest.skip(f"docs/results/{folder}/ holds no results.json yet")
    prov = json.loads((committed / "provenance.json").read_text())
    scale = Scale.named(prov["settings"]["scale"]["name"])
    assert prov["settings"]["scale"] == {k: v for k, v in vars(scale).items() if k != "workers"}
    run = PaperReproduction(tmp_path / "regenerated", scale, seed=prov["settings"]["seed"], gate=prov["gate"])
    table = run.write_outputs(json.loads((committed / "results.json").read_text()))
    assert table.read_text() == (committed / "table.md").read_text()


def test_the_figures_told_beside_table_i_are_its_committed_trials():
    """The prose after Table I quotes counts of docs/results/paper/results.json (a row per trial: grains, peak force,
    stops); each is recomputed here (issue 32: figures derived from no committed file are defects)."""
    text = " ".join((ROOT / "README.md").read_text().split())
    trials = json.loads((ROOT / "docs" / "results" / "paper" / "results.json").read_text())

    def rows(row_set, column=None, position=None):
        return [t for t in trials if t["row_set"] == row_set and column in (None, t["column"])
                and position in (None, t["row"])]

    def count(ts):
        return f"{sum(t['success'] for t in ts)}/{len(ts)}"

    def per_success(ts):
        ok = [t["grains"] for t in ts if t["success"]]
        return f"{sum(ok) / len(ok):.1f}"

    circles = (f"A1-A7r_s1 {count(rows('learned', 'A1-A7r_s1'))}, A1-A7r_s1s4 at s1 "
               f"{count(rows('learned', 'A1-A7r_s1s4', 's1'))}, A1_s1 {count(rows('learned', 'A1_s1'))}, A4_s4 "
               f"{count(rows('learned', 'A4_s4'))}")
    assert circles in text
    at_s4 = [t for c in ("A1-A7r_s1s4", "A1A4_s1s4") for t in rows("learned", c, "s4") if not t["success"]]
    assert len(at_s4) == 8 and all(t["grains"] == 0 for t in at_s4) and "all eight scooped 0 grains" in text
    assert sum(t["peak_force"] <= 6 for t in at_s4) == 7 and "seven of them pressing ≤ 6 N" in text
    learned = rows("learned")
    assert (f"Learned {count(learned)}, {per_success(learned)} grains a successful scoop (the paper-scale planner: "
            f"13.8), peak {max(t['peak_force'] for t in learned):.1f} N, no protective stop") in text
    assert not any(t["protective_stops"] for t in learned)
    rgb, depth = rows("learned", "A1_s1"), rows("learned (depth)", "A1_s1")
    assert count(rgb) == count(depth) and f"RGB- and depth-DCAE tie at {count(rgb)}" in text
    hybrid, retarget = rows("hybrid"), rows("retarget")
    stopped = [t for t in hybrid if t["protective_stops"]]
    assert f"The hybrid succeeds {count(hybrid)} ({per_success(hybrid)} grains a successful scoop" in text
    assert len(stopped) == 1 and f"at {stopped[0]['peak_force']:.1f} N" in text
    assert (f"scooped {stopped[0]['grains']} grains) and the retarget policy {count(retarget)} "
            f"({per_success(retarget)})") in text


def test_without_results_the_section_says_not_yet_regenerated(tool, tmp_path):
    assert tool.demo_section(tmp_path / "none").startswith("*Not yet regenerated*")
    assert tool.paper_small_section(tmp_path / "none").startswith("*Not yet regenerated*")
    assert tool.paper_section(tmp_path / "none").startswith("*Not yet regenerated*")
    assert tool.compare_section(tmp_path / "none").startswith("*Not yet regenerated*")


def test_check_names_a_stale_section_and_from_refuses_an_unfinished_run(tool, tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- results:demo -->\n| typed | by hand |\n<!-- /results:demo -->\n")
    assert tool.main(["--check", "--readme", str(readme)]) == 1
    assert "sections demo differ" in capsys.readouterr().err
    (tmp_path / "half").mkdir()
    assert tool.main(["--from", str(tmp_path / "half"), "--readme", str(readme)]) == 2
    assert "neither a finished demo" in capsys.readouterr().err


def test_from_takes_a_paper_reproduction_of_either_scale_into_its_own_folder(tool, tmp_path):
    run = tmp_path / "runs" / "paper_small"
    run.mkdir(parents=True)
    (run / "table.md").write_text("| learned | A1_s1 |\n|---|---|\n| position s1 | ○ (50 %) |\n")
    (run / "paper.json").write_text(json.dumps({"scale": {"name": "small"}, "seed": 0}))
    dest = tool.copy_run(run, results=tmp_path / "docs" / "results")
    section = tool.paper_small_section(dest, root=tmp_path)
    assert "| position s1 | ○ (50 %) |" in section and "predates provenance.json" in " ".join(section.split())
    (run / "paper.json").write_text(json.dumps({"scale": {"name": "paper"}, "seed": 0}))
    (run / "table.md").write_text("# Table I\n\n| learned | A1_s1 |\n|---|---|\n| position s1 | ○ 3/5 |\n")
    (run / "provenance.json").write_text(json.dumps({"sessions": [], "stages_s": {"1": 600.0, "2": 1200.0}}))
    dest = tool.copy_run(run, results=tmp_path / "docs" / "results")
    assert dest.name == "paper" and (dest / "table.md").is_file()
    # The run writes no README.md: the copy gets one saying what it shows and where it came from.
    assert json.loads((dest / "provenance.json").read_text())["written"] == ["README.md"]
    assert "`workbench experiment paper --scale paper`" in (dest / "README.md").read_text()
    section = " ".join(tool.paper_section(dest, root=tmp_path).split())
    assert "| position s1 | ○ 3/5 |" in section and "summed to 30 min" in section and "Table I" not in section
    (run / "paper.json").write_text(json.dumps({"scale": {"name": "huge"}, "seed": 0}))
    with pytest.raises(tool.ReadmeError, match="no known scale"):
        tool.copy_run(run, results=tmp_path / "docs" / "results")


def test_from_takes_a_comparison_under_its_name_and_the_section_tabulates_it(tool, tmp_path):
    from workbench.eval.report import write_report

    run = tmp_path / "runs" / "compare_x"
    (run / "cases").mkdir(parents=True)
    rows = [{"policy": p, "position": pos, "trial": k, "bowl": "yellow", "volume": "high", "seed": k,
             "success": ok, "grains": g, "duration": 8.0, "learned_share": 1.0 if p == "learned" else 0.0,
             "fallbacks": 0, "switches": [], "bowl_xy": xy, "stamp": {"case": "stamped"}}
            for p, pos, k, ok, g, xy in [*(("learned", "s1", k, True, 30, [0.5, 0.0]) for k in range(5)),
                                         ("learned", "grid_0_0", 0, False, 0, [0.41, -0.09]),
                                         ("planner", "s1", 0, True, 10, [0.5, 0.0]),
                                         ("planner", "grid_0_0", 0, False, 2, [0.41, -0.09]),
                                         ("mixed", "s1", 0, True, 26, [0.5, 0.0]),
                                         ("mixed", "grid_0_0", 0, True, 22, [0.41, -0.09])]]
    write_report(rows, run, demonstrated_xy=[(0.5, 0.0)])
    assert "stamp" not in json.loads((run / "results.json").read_text())["cases"][0]  # in cases/ only
    (run / "provenance.json").write_text(json.dumps({"sessions": [
        {"command": "workbench compare --lstm runs/demo/lstm.pt --grid-step 1 --out runs/compare_x",
         "seconds": 3600.0, "finished": "2026-12-15T22:00:00+0000", "cpu_cores": 2,
         "commit": "468025b0000000000000000000000000000000000", "dirty": False}], "workers": 2}))
    with pytest.raises(tool.ReadmeError, match="leave --name out"):
        tool.copy_run(_demo_folder(tmp_path / "runs" / "demo"), results=tmp_path / "docs" / "results", name="x")
    dest = tool.copy_run(run, results=tmp_path / "docs" / "results", name="demo_models")
    assert dest == tmp_path / "docs" / "results" / "compare" / "demo_models"
    assert {"report.md", "results.json", "eval_info.json", "heatmap.png", "provenance.json"} <= {
        p.name for p in dest.iterdir()} and not (dest / "cases").exists()
    section = tool.compare_section(dest.parent, root=tmp_path)
    prose = " ".join(section.split())
    assert "#### demo_models" in section and "at commit 468025b (2026-12-15), 3600 s on 2 CPU cores" in prose
    assert "30.0 grains per successful learned scoop at the LSTM's demonstrated positions (over 5)" in prose
    # mixed: 2/2 (Wilson 34-100 %), 24 grains a success = 80 % of the learned 30, won grid_0_0 from the planner
    assert "| mixed | 2/2 = 100 % (34–100 %) | 24.0; 24 [23–25] | 24.0 | 80 % | 1 / 0 | 0 % | – |" in section
    assert "| planner | 1/2 = 50 % (9–91 %) | 10.0; 10 [10–10] | 6.0 | 33 % | 0 / 0 | 0 % | – |" in section
    assert "docs/results/compare/demo_models/heatmap.png" in section
    assert "docs/results/compare/demo_models/grains_heatmap.png" in section
