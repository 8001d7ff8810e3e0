"""Long commands show progress: analyze's bar counts exactly the work it does."""
from __future__ import annotations


def test_analyze_progress_bar_reaches_its_total(tmp_path, monkeypatch, capsys):
    from cosim.cli.main import main
    from cosim.studies.analysis import study
    seen = []
    close = study._Bar.close

    def record(self):
        seen.append((self.done, self.total, self.show))
        close(self)

    monkeypatch.setattr(study._Bar, "close", record)
    assert main(["analyze", "--plants", "linear", "--controllers", "dsta,dsmr", "--at", "1,0,0", "--nominal",
                 "paper,full", "--tde", "1", "--reference", "causal", "--lipschitz", "1,1,1", "--out",
                 str(tmp_path / "a")]) == 0
    # 1 linearisation + 2 x 2 closed loops + 2 Theorem 1 cases (DSTA only) + 1 + 2 + 4 figures
    assert seen == [(14, 14, True)]
    assert "analyze:" in capsys.readouterr().err
    assert main(["analyze", "--plants", "linear", "--controllers", "dsmr", "--at", "1,0,0", "--nominal", "full",
                 "--tde", "1", "--reference", "causal", "--no-figures", "--quiet", "--out", str(tmp_path / "b")]) == 0
    assert seen[-1] == (1 + 1, 2, False) and "analyze:" not in capsys.readouterr().err
