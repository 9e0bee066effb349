"""Fine-tuning in rounds: chained fine-tunes whose later views label the tuned model's picks."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from grasptune.cli import main
from grasptune.errors import GrasptuneError
from grasptune.learn import stages
from grasptune.learn.model import load_model
from grasptune.learn.stages import (
    ROUND_SEED_STEP,
    DataOptions,
    finetune_model,
    round_data,
    round_path,
    round_views,
    train_model,
)
from grasptune.learn.train import FINETUNE_DEFAULTS, TrainConfig, partial_path

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

FAST = replace(FINETUNE_DEFAULTS, epochs=1)
VIEWS = DataOptions(labels="friction", scene_views=2, scene_labels="force-closure", seed=3)


@pytest.fixture(scope="module")
def base_and_box(box_and_can_datasets, tmp_path_factory):
    """A base model trained on a cylinder, the box's dataset to fine-tune it on, the cylinder's."""
    box, can = box_and_can_datasets
    base = tmp_path_factory.mktemp("rounds") / "base.pt"
    data = DataOptions(labels="friction", scene_views=0)
    train_model([can], base, train_config=TrainConfig(epochs=1), data=data)
    return base, box, can


def weights(model) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in model.state_dict().items()}


def same_weights(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_round_views_split_the_views_evenly_and_each_round_draws_its_own_seed():
    assert round_views(96, 2) == [48, 48]
    assert round_views(5, 2) == [3, 2]
    assert round_views(7, 1) == [7]
    assert sum(round_views(97, 3)) == 97
    data = DataOptions(scene_views=96, seed=4)
    assert round_data(data, 1, 0) == data
    second = round_data(data, 2, 1)
    assert (second.scene_views, second.seed) == (48, 4 + ROUND_SEED_STEP)


def test_rounds_are_chained_finetunes_whose_views_the_previous_round_chooses(
    base_and_box, tmp_path, monkeypatch
):
    base, box, _ = base_and_box
    # the chain by hand: round 2 starts from round 1's file, with its own views and seed
    first = finetune_model(
        [box], tmp_path / "r0.pt", base=base, train_config=FAST, data=round_data(VIEWS, 2, 0)
    )
    chained = finetune_model(
        [box], tmp_path / "r1.pt", base=first.out, train_config=FAST, data=round_data(VIEWS, 2, 1)
    )
    choosers = []  # the weights of the model choosing each round's top candidates
    view_scorer = stages._view_scorer

    def recording(model):
        choosers.append(weights(model))
        return view_scorer(model)

    monkeypatch.setattr(stages, "_view_scorer", recording)
    out = tmp_path / "rounds.pt"
    result = finetune_model([box], out, base=base, train_config=FAST, data=VIEWS, rounds=2)
    tuned = load_model(out)
    assert same_weights(weights(tuned.model), weights(load_model(chained.out).model))
    assert same_weights(choosers[0], weights(load_model(base).model))
    assert same_weights(choosers[1], weights(load_model(first.out).model))
    described = result.meta["rounds"]
    assert [r["scene_views"] for r in described] == [1, 1]
    assert [r["seed"] for r in described] == [3, 3 + ROUND_SEED_STEP]
    assert [h["round"] for h in result.history] == [1, 2]
    assert result.meta["data"]["scene_views"] == 2
    # the object is kept once in the replay set, by the rounds and by the hand-made chain
    assert tuned.extra["replay"]["names"] == ["can", "box"]
    assert load_model(chained.out).extra["replay"]["names"] == ["can", "box"]
    assert not round_path(out, 0).exists() and not partial_path(out).exists()


def test_an_interrupted_fine_tune_in_rounds_continues_after_its_last_finished_round(
    base_and_box, tmp_path, monkeypatch
):
    base, box, _ = base_and_box
    whole = finetune_model(
        [box], tmp_path / "whole.pt", base=base, train_config=FAST, data=VIEWS, rounds=2
    )
    fit = stages.fit
    calls = {"fit": 0, "load": 0}

    def interrupted_second(*args, **kwargs):
        calls["fit"] += 1
        if calls["fit"] == 2:
            raise KeyboardInterrupt
        return fit(*args, **kwargs)

    monkeypatch.setattr(stages, "fit", interrupted_second)
    out = tmp_path / "tuned.pt"
    with pytest.raises(KeyboardInterrupt):
        finetune_model([box], out, base=base, train_config=FAST, data=VIEWS, rounds=2)
    assert round_path(out, 0).is_file() and not out.exists()

    load_all = stages._load_all

    def counted(*args, **kwargs):
        calls["load"] += 1
        return load_all(*args, **kwargs)

    monkeypatch.setattr(stages, "fit", fit)
    monkeypatch.setattr(stages, "_load_all", counted)
    result = finetune_model([box], out, base=base, train_config=FAST, data=VIEWS, rounds=2)
    assert calls["load"] == 1  # round 1 is not redone
    assert same_weights(weights(load_model(out).model), weights(load_model(whole.out).model))
    resumed = [(r["scene_views"], r["seed"]) for r in result.meta["rounds"]]
    assert resumed == [(r["scene_views"], r["seed"]) for r in whole.meta["rounds"]]
    assert not round_path(out, 0).exists()

    # a waiting round belongs to its run: a re-run with another seed does both rounds anew
    again = tmp_path / "again.pt"
    calls["fit"] = 0
    monkeypatch.setattr(stages, "fit", interrupted_second)
    with pytest.raises(KeyboardInterrupt):
        finetune_model([box], again, base=base, train_config=FAST, data=VIEWS, rounds=2)
    monkeypatch.setattr(stages, "fit", fit)
    calls["load"] = 0
    other = replace(VIEWS, seed=5)
    finetune_model([box], again, base=base, train_config=FAST, data=other, rounds=2)
    assert calls["load"] == 2


def test_rounds_replaying_given_datasets_also_replay_the_previous_rounds_examples(
    base_and_box, tmp_path, monkeypatch
):
    base, box, can = base_and_box
    replayed, kept_sets = [], []
    fit, replay_examples = stages.fit, stages.replay_examples

    def recording(model, train, val, config, **kwargs):
        # per replayed object, its examples (replay and its validation part)
        parts = (kwargs["replay"], val["replay_val"])
        replayed.append(
            {
                n: sum(int((p.source == i).sum()) for p in parts)
                for i, n in enumerate(parts[0].names)
            }
        )
        return fit(model, train, val, config, **kwargs)

    def kept(replay, *args):  # a model file's replay set (not the given datasets) made examples
        kept_sets.append(list(replay["names"]))
        return replay_examples(replay, *args)

    monkeypatch.setattr(stages, "fit", recording)
    monkeypatch.setattr(stages, "replay_examples", kept)
    # Fewer than the box's examples, so that round 1 keeps exactly this many of them.
    monkeypatch.setattr(stages, "REPLAY_PER_OBJECT", 100)
    out = tmp_path / "m.pt"
    result = finetune_model(
        [box], out, base=base, train_config=FAST, data=VIEWS, replay_paths=[can], rounds=2
    )
    # round 1 replays the cylinder's dataset, not the base model's own replay set; round 2 the
    # dataset and the box examples round 1 kept
    assert kept_sets == [["box"]]
    assert list(replayed[0]) == ["can"] and replayed[0]["can"] > 0
    assert list(replayed[1]) == ["can", "box"] and replayed[1]["box"] == 100
    assert len(result.meta["rounds"]) == 2
    assert load_model(out).extra["replay"]["names"] == ["can", "box"]


def test_rounds_need_a_table_view_each(base_and_box, tmp_path, capsys):
    base, box, _ = base_and_box
    with pytest.raises(GrasptuneError, match="at least 3 table views"):
        finetune_model([box], tmp_path / "m.pt", base=base, data=VIEWS, rounds=3)
    with pytest.raises(GrasptuneError, match="at least 1"):
        finetune_model([box], tmp_path / "m.pt", base=base, data=VIEWS, rounds=0)
    args = ["finetune", str(box), "--base", str(base), "--out", str(tmp_path / "m.pt")]
    assert main([*args, "--scene-views", "0", "--rounds", "2"]) == 2
    assert "--rounds 2 needs at least 2 table views" in capsys.readouterr().err
    assert not (tmp_path / "m.pt").exists()
