"""The eigen-solve's ETA: from the block solves while the solve is as fast as foreseen, then
from the pairs converged (unknown while none has), never 0 s for a solve that goes on."""

from __future__ import annotations

import io

from o3d_schrodinger import pipeline, progress
from o3d_schrodinger.pipeline import SOLVES_PER_PAIR, eigen_fraction


def test_a_slow_solve_is_not_given_an_eta_of_0_s(monkeypatch):
    now = [0.0]
    monkeypatch.setattr(progress.time, "perf_counter", lambda: now[0])
    out = io.StringIO()
    k = 100
    task = progress.Task("eigen-solve", k, enabled=True, bar=False, stream=out, interval=5.0,
                         min_seconds=0.0, unit="pairs converged")
    lines = []
    # a solve four times slower than foreseen: 1480 solves in 4 minutes, no pair converged
    # until the end of the third minute
    for second in range(5, 241, 5):
        now[0] = float(second)
        solves = int(4 * SOLVES_PER_PAIR * k * second / 240)
        done = 0 if second < 180 else int(k * (second - 180) / 60)
        task.update(done, f"{solves} solves", fraction=eigen_fraction(done, k, solves, k))
        lines.append(task.text())
    etas = [ln.rsplit(", ", 1)[1] for ln in lines]
    assert "ETA 0 s" not in etas[:-1]
    assert etas[30] == "ETA unknown"                      # 150 s: beyond the forecast, no pair yet
    assert etas[40].startswith("ETA ")                     # 205 s: paced by the pairs converged
    assert eigen_fraction(k, k, 10 * k, k) == 1.0


def test_a_fast_solve_is_paced_by_its_solves():
    assert eigen_fraction(0, 100, int(0.5 * SOLVES_PER_PAIR * 100), 100) == 0.5
    assert pipeline.eigen_fraction(3, 100, int(0.95 * SOLVES_PER_PAIR * 100), 100) is None


def test_describe_hands_the_task_no_fraction_past_the_forecast(monkeypatch):
    from conftest import icosphere

    real = pipeline.eigenpairs
    seen = []

    def slow(S, k, **kw):                      # the solver reports 3x the foreseen solves
        report = kw["progress"]
        for solves in (10, int(SOLVES_PER_PAIR * k), int(3 * SOLVES_PER_PAIR * k)):
            report(0, k, solves)
        return real(S, k, **kw)

    def spy(self, done, extra="", fraction=None):
        seen.append((done, fraction))

    monkeypatch.setattr(pipeline, "eigenpairs", slow)
    monkeypatch.setattr(progress.Task, "update", spy)
    v, f = icosphere(2)
    pipeline.describe((v, f), potential="none", k=10, backend="numpy")
    assert seen[:3] == [(0, 10 / (SOLVES_PER_PAIR * 10)), (0, None), (0, None)]
