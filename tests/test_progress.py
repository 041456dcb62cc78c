"""Progress bars with an ETA on the long commands: a stage bar for validate."""

import pytest

from memetic_mj.cli import main
from memetic_mj.experiments.context import StageBar


class _Recorder:
    made = []

    def __init__(self, total=None, desc=None, unit=None, disable=None, leave=None):
        self.total, self.desc, self.unit, self.disable = total, desc, unit, disable
        self.n, self.closed, self.postfix = 0, False, []
        _Recorder.made.append(self)

    def update(self, n=1):
        self.n += n

    def set_postfix_str(self, s):
        self.postfix.append(s)

    def close(self):
        self.closed = True


@pytest.fixture
def bars(monkeypatch):
    import tqdm.auto

    _Recorder.made = []
    monkeypatch.setattr(tqdm.auto, "tqdm", _Recorder)
    return _Recorder.made


def test_a_stage_bar_counts_each_stage_and_logs_it(bars):
    logged = []
    with StageBar(3, "job", logged.append) as bar:
        for msg in ("one", "two", "three"):
            bar(msg)
    (b,) = bars
    assert (b.total, b.unit, b.n, b.closed, b.disable) == (3, "stage", 3, True, None)
    assert logged == ["one", "two", "three"] and b.postfix == logged
    with pytest.raises(RuntimeError), StageBar(3, "job", logged.append, progress=False) as bar:
        bar("one")
        raise RuntimeError
    assert bars[1].disable is True and bars[1].n == 0 and bars[1].closed  # a failed stage is not counted done


@pytest.mark.parametrize("extra, stages", [([], 3), (["--sweep"], None)])
def test_validate_shows_a_bar_over_its_stages(tmp_path, bars, monkeypatch, extra, stages):
    import memetic_mj.experiments.validation as V
    from memetic_mj.experiments.physics_sweep import SWEEP

    stages = stages or 3 + len(SWEEP)

    def fake(cfg, out, vc, progress):
        for i in range(stages):
            progress(f"stage {i}")
        return {"horizon_hitch_rms_deg": 0.1}

    monkeypatch.setattr(V, "validate", fake)
    assert main(["validate", "--out", str(tmp_path / "v"), *extra]) == 0
    (b,) = bars
    assert (b.total, b.n, b.unit) == (stages, stages, "stage")
    bars.clear()
    assert main(["validate", "--out", str(tmp_path / "v"), "--no-progress", *extra]) == 0
    assert bars[0].disable is True


def test_progress_lines_from_threads_at_once_stay_whole(capsys):
    """reproduce's experiments log from threads at once: every line comes out whole, none
    spliced into another, even when threads switch as often as they can."""
    import sys
    import threading

    from memetic_mj.cli import progress_line

    log = progress_line("reproduce")
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        threads = [threading.Thread(target=lambda i=i: [log(f"e{i}: line {j}") for j in range(300)]) for i in range(6)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)
    lines = capsys.readouterr().out.split("\n")
    assert lines[-1] == ""
    assert sorted(lines[:-1]) == sorted(f"reproduce: e{i}: line {j}" for i in range(6) for j in range(300))
