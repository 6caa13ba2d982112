"""A run written by `dexco codesign` read back as tables; `dexco.codesign` runs, stops and resumes it in-process."""

import json
import os
import signal
import sqlite3
import time

import pytest

import dexco
from conftest import cli_error, rows, run_cli

#: A tiny codesign (every stage, seconds of work), merged over the quick preset.
TINY = """threads = 2
parallel_designs = 1
friction_objects = ["cube", "set10:1"]
[stage1]
params = ["kp", "tip_friction"]
samples = 3
random_starts = 2
steps = 10
mppi = { samples = 6, horizon = 8, knots = 3 }
[stage2]
samples = 3
random_starts = 2
steps = 10
mppi = { samples = 6, horizon = 8, knots = 3 }
[grid]
points = 2
[fingertips]
values = []
[confirm]
seeds = [500, 501]
race = { looks = [2], min_accept = 2, alpha = 0.6 }
[stage3]
objects = ["heldout10:0"]
seeds = [1000]
steps = 10
dial = { samples = 8, iterations_init = 2 }
mppi = { samples = 6, horizon = 8, knots = 3 }
"""


@pytest.fixture(scope="module")
def run(dexco_bin, tmp_path_factory):
    root = tmp_path_factory.mktemp("codesign")
    config = root / "tiny.toml"
    config.write_text(TINY)
    out = root / "run"
    done = run_cli(dexco_bin, "codesign", "--config", str(config), "--out", str(out))
    assert done.returncode == 0, done.stdout + done.stderr
    return config, out


def test_the_store_reads_back_with_its_counts(run):
    _, out = run
    r = dexco.open_run(out)
    db = sqlite3.connect(out / "runs.sqlite")
    stored = db.execute("SELECT id, search, status, pair_values FROM evaluations ORDER BY id").fetchall()
    evaluations = rows(r.evaluations)
    assert [(e["id"], e["search"], e["status"]) for e in evaluations] == [s[:3] for s in stored]
    n_pairs = sum(len(json.loads(s[3])) for s in stored if s[3])
    pairs = rows(r.pairs)
    assert len(pairs) == n_pairs > 0
    by_search = {}
    for p in pairs:
        by_search[p["search"]] = by_search.get(p["search"], 0) + 1
    assert by_search["stage3/best/mppi"] == 1 and by_search["stage3/baseline/dial"] == 1
    # Every row's design is there, a column per parameter.
    assert all(e["design.kp"] is not None for e in evaluations)
    # The resolved config as pinned in the store, and as a table.
    pinned = db.execute("SELECT value FROM meta WHERE key = 'config'").fetchone()
    assert pinned is not None and r.config_toml == pinned[0]
    assert r.config["stage1"]["params"] == ["kp", "tip_friction"]
    assert r.finished
    # Stage 3: the hands against the baseline and the paper's hand, in rotation and return, over one pair (a
    # hand against itself is no row: the race may keep the baseline or choose the paper's hand).
    tests = rows(r.stage3)
    labels = {(t["controller"], t["comparison"], t["metric"]) for t in tests}
    assert labels & {("mppi", "best − baseline", "rotation"), ("mppi", "paper − baseline", "rotation")}
    assert ("mppi", "search best − paper", "return") in labels
    assert all(t["n"] == 1 for t in tests)
    assert {s["param"] for s in rows(r.stage1)} == {"kp", "tip_friction"}


def test_codesign_resumes_a_run_and_reads_it_back(run):
    config, out = run
    before = len(rows(dexco.open_run(out).evaluations))
    again = dexco.codesign("quick", out, config=config, echo=False)
    assert len(rows(again.evaluations)) == before


def outcomes(r):
    """What two runs of one config must agree on, whatever stopped them: each evaluation's search, step,
    status and score."""
    return sorted((e["search"], e["step"], e["status"], e["score"]) for e in rows(r.evaluations))


def test_ctrl_c_stops_codesign_in_process_and_the_same_call_resumes_to_the_cli_run(run, tmp_path):
    config, cli_out = run
    out = tmp_path / "py"
    seen, interrupted = [], []

    def progress(stage, done, total, taken_up, best):
        seen.append((stage, done, total, taken_up))
        # Once stage 1 is under way, SIGINT to this process, as a terminal's Ctrl-C; the callback waits for it,
        # so that the interrupt lands while evaluations run.
        if stage == "stage 1" and done == 2 and not interrupted:
            interrupted.append(done)
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(30)

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        began = time.monotonic()
        with pytest.raises(KeyboardInterrupt):
            dexco.codesign("quick", out, config=config, echo=False, progress=progress)
        stopped_in = time.monotonic() - began
    finally:
        signal.signal(signal.SIGINT, previous)
    assert stopped_in < 25, f"the run took {stopped_in:.1f} s to stop"
    db = sqlite3.connect(out / "runs.sqlite")
    statuses = [s for (s,) in db.execute("SELECT status FROM evaluations")]
    db.close()
    assert "running" not in statuses, "a cancelled evaluation kept its lease"
    assert dexco.open_run(out).finished is False
    # The same call resumes: the stage's first evaluations are taken up, not run again; the account arrives
    # line by line; the rows are the command line's.
    seen.clear()
    lines = []
    resumed = dexco.codesign("quick", out, config=config, echo=lines.append, progress=progress)
    first = next(p for p in seen if p[0] == "stage 1")
    assert first[3] == 1, f"the resumed stage 1 did not take up its done evaluations: {seen[:3]}"
    assert any(line.startswith("choice: ") for line in lines), lines
    assert lines[-1].startswith("codesign finished in "), lines
    assert resumed.finished
    assert outcomes(resumed) == outcomes(dexco.open_run(cli_out))


def test_the_chosen_design_is_the_one_the_report_and_compare_read(dexco_bin, run):
    _, out = run
    r = dexco.open_run(out)
    best = dexco.Design.from_file(out / "best_design.toml")
    assert r.chosen == best.values()
    changes = best.changes()
    named = ", ".join(f"{k} {v:.4f}" for k, v in sorted(changes.items())) or "the baseline"
    done = run_cli(dexco_bin, "compare", str(out), str(out))
    assert done.returncode == 0, done.stderr
    assert f"chosen hand {named}\n" in done.stdout, done.stdout


def test_a_run_whose_choice_cannot_be_read_raises_the_cli_message(dexco_bin, run, tmp_path):
    _, out = run
    copy = tmp_path / "copy"
    copy.mkdir()
    (copy / "runs.sqlite").write_bytes((out / "runs.sqlite").read_bytes())
    db = sqlite3.connect(copy / "runs.sqlite")
    db.execute("UPDATE meta SET value = '{\"candidates\": 3}' WHERE key = 'choice'")
    db.commit()
    db.close()
    with pytest.raises(ValueError) as e:
        dexco.open_run(copy)
    assert str(e.value) == cli_error(dexco_bin, "report", str(copy))
    assert "the stored `choice` cannot be read" in str(e.value)


def test_bad_runs_and_configs_raise_the_cli_message(dexco_bin, tmp_path):
    with pytest.raises(ValueError) as e:
        dexco.open_run(tmp_path)
    assert str(e.value) == cli_error(dexco_bin, "report", str(tmp_path))
    bad = tmp_path / "bad.toml"
    bad.write_text("[stage1]\nsamples = -3\n")
    expected = cli_error(dexco_bin, "codesign", "--config", str(bad), "--out", str(tmp_path / "r"))
    with pytest.raises(ValueError) as e:
        dexco.codesign("quick", tmp_path / "r", config=bad, echo=False)
    assert str(e.value) == expected


def test_a_postgresql_store_reads_back_like_the_sqlite_run(dexco_bin, run, tmp_path):
    url = os.environ.get("DEXCO_TEST_POSTGRES")
    if not url:
        pytest.skip("no PostgreSQL server: `cargo test --release --test python` starts one (DEXCO_TEST_POSTGRES)")
    config, sqlite_out = run
    out = tmp_path / "pg"
    done = run_cli(dexco_bin, "codesign", "--config", str(config), "--out", str(out), "--store", url, "--study", "py")
    assert done.returncode == 0, done.stdout + done.stderr
    shared, local = dexco.open_run(out, store=url, study="py"), dexco.open_run(sqlite_out)
    assert shared.finished
    # The same config evaluates the same designs on the same pairs, one after the other, in either store.
    key = lambda e: (e["search"], e["step"], e["status"])  # noqa: E731
    assert sorted(map(key, rows(shared.evaluations))) == sorted(map(key, rows(local.evaluations)))
    assert len(rows(shared.pairs)) == len(rows(local.pairs))
    assert len(rows(shared.stage3)) == len(rows(local.stage3)) > 0
    assert shared.config_toml == local.config_toml
