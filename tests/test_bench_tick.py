"""``hexapod bench tick`` runs end to end (the numbers themselves are not asserted)."""
import json

from hexapod.tools import cli


def test_bench_tick_json(capsys):
    assert cli.main(["bench", "tick", "--ticks", "200", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["ticks"] == 200 and rep["states"] == {"walking": 200}
    assert 0 < rep["median_us"] <= rep["p99_us"] <= rep["max_us"]
    assert rep["margin_min_mm"] > 0


def test_bench_tick_rejects_too_few_ticks(capsys):
    assert cli.main(["bench", "tick", "--ticks", "5"]) == 2
    assert "--ticks" in capsys.readouterr().err


def test_bench_tick_with_touchdown_walks_without_faults(capsys):
    assert cli.main(["bench", "tick", "--ticks", "300", "--touchdown", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["touchdown"] and rep["states"] == {"walking": 300}
    assert rep["margin_min_mm"] > 0
