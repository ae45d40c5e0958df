import json

from cssdf.cli import main


def test_train_then_eval(planar_data, tmp_path, capsys):
    out = tmp_path / "m"
    assert (
        main(
            [
                "train",
                "--data",
                str(planar_data),
                "--out",
                str(out),
                "--epochs",
                "2",
                "--width",
                "16",
                "--depth",
                "1",
                "--dropout",
                "0",
                "--test",
                str(planar_data),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "trained 2 epochs" in text and "held-out test set" in text
    meta = json.loads((out / "model.json").read_text())
    assert meta["command"].startswith("cssdf ") and "test" in meta["metrics"] and meta["net"]["width"] == 16
    assert main(["eval", "--model", str(out), "--data", str(planar_data), "--json"]) == 0
    text = capsys.readouterr().out
    for key in (
        "MAE (rad)",
        "gradient similarity",
        "boundary FPR",
        "boundary FNR",
        "BSR",
        "class ratio",
        "MAE |d| in [0, 0.05)",
    ):
        assert key in text
    assert abs(json.loads(text[text.index("{") :])["mae"] - meta["metrics"]["test"]["mae"]) < 1e-9


def test_eval_unknown_model(planar_data, capsys):
    assert main(["eval", "--model", "ur10", "--data", str(planar_data)]) == 2
    assert "no pretrained field 'ur10'" in capsys.readouterr().err


def test_eval_field_scores_the_query_engine(planar_data, capsys):
    """--field scores what the shipped field answers (network inside its certified bounds), not the network."""
    assert main(["eval", "--model", "planar2", "--data", str(planar_data), "--json", "--field"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("field planar2 on")
    field = json.loads(text[text.index("{") :])
    assert main(["eval", "--model", "planar2", "--data", str(planar_data), "--json"]) == 0
    text = capsys.readouterr().out
    net = json.loads(text[text.index("{") :])
    assert (
        field["samples"] == net["samples"] and field.keys() == net.keys() and field["mae"] < net["mae"]
    )  # the bounds only move values toward the truth
