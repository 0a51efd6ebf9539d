"""Tests of torchrl_cdd.analysis: curves, U-shape score, Welch test, PCA, figures and the command line.

Everything runs on synthetic data: small fake ``episodes.csv`` files written under ``tmp_path``, synthetic
curves and a synthetic factorised latent.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import ttest_ind

from torchrl_cdd.analysis import (
    EPISODE_COLUMNS,
    CommandLatents,
    Episodes,
    command_latent_pca,
    condition_curves,
    imagined_vision_error,
    load_conditions,
    load_run,
    load_runs,
    plot_command_pca,
    plot_exception_curves,
    plot_learned_vs_unlearned,
    plot_mental_planning,
    plot_u_scores,
    quantile_band,
    read_episodes,
    rolling_success,
    save_figure,
    save_planning_arrays,
    success_curves,
    u_shape_score,
    welch_test,
    write_embedding,
    write_episodes,
)
from torchrl_cdd.analysis.cli import main
from torchrl_cdd.language import VERBS, Goal

# ---------------------------------------------------------------------------------------------------------------
# Synthetic data


def _episodes(rows: list[dict]) -> Episodes:
    defaults = {"colour": 0, "shape": 0, "split": "train", "is_exception": 0, "reward": 0.0, "steps": 30}
    full = [{**defaults, **r} for r in rows]
    return Episodes.from_columns(**{k: [r[k] for r in full] for k in full[0]})


def _reference_rolling(entries: list[int | None], window: int) -> np.ndarray:
    """The reference's list semantics, written out literally (reference_code.rst §4.8): None repeats the previous value,
    otherwise the mean of the non-None entries among the last ``window``; the first None is 0."""
    out = [0.0 if entries[0] is None else float(entries[0])]
    for i in range(1, len(entries)):
        if entries[i] is None:
            out.append(out[-1])
        else:
            win = [x for x in entries[max(0, i - window + 1) : i + 1] if x is not None]
            out.append(sum(win) / len(win))
    return np.array(out)


def _fake_run(
    path: Path, *, seed: int, epochs: int = 1200, verbs=(0, 3), exceptions: str | None = None, exc_frac: float = 0.25
) -> Path:
    """A run whose success rises over training; exception goals follow a U (``"swap"``) or rise (``"control"``)."""
    rng = np.random.default_rng(seed)
    t = np.arange(epochs) / epochs
    rows = []
    for e in range(epochs):
        is_exc = exceptions is not None and rng.random() < exc_frac
        verb = int(rng.choice(verbs))
        if is_exc:
            verb = 0
            if exceptions == "swap":  # good, then worse, then good again
                p = 0.15 + 0.8 * np.interp(t[e], [0, 0.3, 0.55, 1.0], [0.0, 0.9, 0.15, 1.0])
            else:
                p = 0.1 + 0.85 * t[e]
        else:
            p = 0.05 + 0.9 * t[e] * (1.0 if verb == verbs[0] else 0.6)
        rows.append(
            {
                "epoch": e,
                "phase": "train",
                "verb": verb,
                "colour": int(rng.integers(6)),
                "shape": int(rng.integers(5)),
                "split": "train",
                "is_exception": int(is_exc),
                "success": int(rng.random() < p),
                "reward": float(rng.normal()),
                "steps": int(rng.integers(1, 31)),
            }
        )
        if e % 50 == 0:
            rows.append(
                {
                    "epoch": e,
                    "phase": "test",
                    "verb": int(rng.choice(verbs)),
                    "colour": int(rng.integers(6)),
                    "shape": int(rng.integers(5)),
                    "split": "test",
                    "is_exception": 0,
                    "success": int(rng.random() < 0.5 * t[e]),
                    "reward": 0.0,
                    "steps": 30,
                }
            )
    path.mkdir(parents=True, exist_ok=True)
    write_episodes(path / "episodes.csv", _episodes(rows))
    return path


def _u_curve(n: int = 2000, noise: float = 0.02, seed: int = 0, valley_at: float = 0.55) -> np.ndarray:
    t = np.linspace(0, 1, n)
    y = np.interp(t, [0, 0.3, valley_at, 1.0], [0.1, 0.85, 0.25, 0.95])
    return y + np.random.default_rng(seed).normal(0, noise, n)


# ---------------------------------------------------------------------------------------------------------------
# Curves


def test_rolling_matches_reference_list_semantics():
    rng = np.random.default_rng(3)
    n = 600
    verb, success, exc = rng.integers(0, 3, n), rng.integers(0, 2, n), rng.random(n) < 0.1
    ep = _episodes(
        [
            {"epoch": i, "phase": "train", "verb": int(v), "success": int(s), "is_exception": int(x)}
            for i, (v, s, x) in enumerate(zip(verb, success, exc, strict=True))
        ]
    )
    for v in range(3):
        entries = [int(s) if (vv == v and not x) else None for vv, s, x in zip(verb, success, exc, strict=True)]
        np.testing.assert_allclose(rolling_success(ep, subset=v, window=40), _reference_rolling(entries, 40))
    entries = [int(s) if x else None for s, x in zip(success, exc, strict=True)]
    np.testing.assert_allclose(rolling_success(ep, subset="exception", window=100), _reference_rolling(entries, 100))
    np.testing.assert_allclose(rolling_success(ep, subset="all", window=7), _reference_rolling(list(success), 7))


def test_rolling_window_hold_and_epoch_axis():
    # verb 0 (watch) at epochs 0, 2, 4 with success 1, 0, 0; verb 1 at epochs 1, 3; one test every 2 epochs.
    rows = [{"epoch": e, "phase": "train", "verb": e % 2, "success": int(e == 0)} for e in range(5)]
    rows += [{"epoch": e, "phase": "test", "split": "test", "verb": 0, "success": int(e == 4)} for e in (0, 2, 4)]
    ep = _episodes(rows)
    watch = rolling_success(ep, subset="watch", window=3)
    # window of 3 *training episodes*: epoch 2 sees epochs 0-2 -> watch at 0, 2 -> 1/2; epoch 4 sees 2-4 -> 0/2.
    np.testing.assert_allclose(watch, [1.0, 1.0, 0.5, 0.5, 0.0])
    be_near = rolling_success(ep, subset=1, window=3)
    np.testing.assert_allclose(be_near, [0.0, 0.0, 0.0, 0.0, 0.0])  # initial 0, then zeros
    # counting only the verb's own episodes instead: epoch 4 averages watch episodes 0, 2, 4 -> 1/3.
    np.testing.assert_allclose(rolling_success(ep, subset="watch", window=3, window_over="subset")[-1], 1 / 3)
    # a verb never commanded stays at the initial value
    np.testing.assert_allclose(rolling_success(ep, subset="push left", window=3), 0.0)
    assert np.isnan(rolling_success(ep, subset="push left", window=3, initial=np.nan)).all()
    # the test phase is held between tests and NaN after the run's last epoch
    test = rolling_success(ep, phase="test", subset="watch", window=500, epochs=np.arange(7))
    np.testing.assert_allclose(test[:5], [0, 0, 0, 0, 1 / 3])
    assert np.isnan(test[5:]).all()


def test_success_curves_combined_and_exceptions(tmp_path):
    run = load_run(_fake_run(tmp_path / "r0", seed=0, exceptions="swap"))
    curves = success_curves(run, window=100, exception_window=200)
    assert set(curves.learned) == {VERBS[0], VERBS[3], "all"}
    assert curves.epochs.shape == (1200,) and curves.exception is not None
    for key in curves.learned:
        np.testing.assert_allclose(curves.combined[key], (curves.learned[key] + 2 * curves.unlearned[key]) / 3)
    # learned curves rise with training
    assert curves.learned["all"][-100:].mean() > curves.learned["all"][100:200].mean() + 0.3
    # the per-verb curves exclude the exception goals, the "all" curve keeps them
    ep = run.episodes
    last_watch = (ep.phase == "train") & (ep.verb == 0) & ~ep.is_exception
    assert curves.learned["watch"][-1] == pytest.approx(ep.success[last_watch][-100:].mean(), abs=0.2)


def test_quantile_band_and_condition(tmp_path):
    arr = np.array([[0.0, 1.0], [1.0, 1.0], [2.0, np.nan], [3.0, np.nan], [4.0, np.nan]])
    band = quantile_band(arr, level=0.99)
    np.testing.assert_allclose(band.median, [2.0, 1.0])
    np.testing.assert_allclose(band.lower, np.nanquantile(arr, 0.005, axis=0))
    np.testing.assert_allclose(band.upper, np.nanquantile(arr, 0.995, axis=0))
    assert band.upper[0] == pytest.approx(3.98)
    rng = np.random.default_rng(0)
    ragged = rng.random((7, 300))
    ragged[rng.random(ragged.shape) < 0.4] = np.nan
    ragged[:, 5] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the all-NaN column
        expected = np.nanquantile(ragged, [0.005, 0.5, 0.995], axis=0)
    got = quantile_band(ragged)
    for ours, theirs in zip((got.lower, got.median, got.upper), expected, strict=True):
        np.testing.assert_allclose(ours, theirs, equal_nan=True)

    runs = [load_run(_fake_run(tmp_path / f"r{i}", seed=i, epochs=600 + 300 * i)) for i in range(3)]
    cond = condition_curves(runs, name="c", window=100)
    assert cond.epochs.shape == (1200,)
    stacked = cond.stack("learned", "all")
    assert stacked.shape == (3, 1200)
    assert np.isnan(stacked[0, 600:]).all() and not np.isnan(stacked[2]).any()  # shorter runs end in NaN
    b = cond.band("learned", "all")
    np.testing.assert_allclose(b.median[:600], np.median(stacked[:, :600], axis=0))
    assert np.all(b.lower <= b.median + 1e-12) and np.all(b.median <= b.upper + 1e-12)
    ref = cond.band("combined", "all", combine="quantiles")
    np.testing.assert_allclose(
        ref.median, (cond.band("learned", "all").median + 2 * cond.band("unlearned", "all").median) / 3
    )


def test_episodes_csv_roundtrip_and_errors(tmp_path):
    run_dir = _fake_run(tmp_path / "run", seed=1, epochs=120)
    ep = read_episodes(run_dir / "episodes.csv")
    assert len(ep) == 120 + 3 and set(ep.phase) == {"train", "test"}
    bad = tmp_path / "bad.csv"
    bad.write_text(
        "epoch,phase,verb,colour,shape,split,is_exception,success,reward,steps\n0,train,9,0,0,train,0,1,0.0,3\n"
    )
    with pytest.raises(ValueError, match="verb=9"):
        read_episodes(bad)
    bad.write_text("epoch,phase\n0,train\n")
    with pytest.raises(ValueError, match="header"):
        read_episodes(bad)
    bad.write_text(
        "epoch,phase,verb,colour,shape,split,is_exception,success,reward,steps\n0,warmup,0,0,0,train,0,1,0,3\n"
    )
    with pytest.raises(ValueError, match="warmup"):
        read_episodes(bad)
    # a second run appended to the first (a rerun without its checkpoint) is refused, not averaged
    text = (run_dir / "episodes.csv").read_text()
    bad.write_text(text + "".join(text.splitlines(keepends=True)[1:6]))
    with pytest.raises(ValueError, match="epochs go back"):
        read_episodes(bad)
    with pytest.raises(ValueError, match="window"):
        rolling_success(ep, window=0)
    with pytest.raises(ValueError, match="unknown verb"):
        rolling_success(ep, subset="dance")


def test_load_conditions_layouts(tmp_path):
    _fake_run(tmp_path / "runs" / "all_curiosity" / "multirun" / "0", seed=0, epochs=60)
    _fake_run(tmp_path / "runs" / "all_curiosity" / "multirun" / "1", seed=1, epochs=60)
    _fake_run(tmp_path / "runs" / "no_curiosity" / "seed0", seed=2, epochs=60)
    conds = load_conditions(tmp_path / "runs")
    assert list(conds) == ["all_curiosity", "no_curiosity"]
    assert [r.name for r in conds["all_curiosity"]] == ["0", "1"]
    flat = load_conditions(tmp_path / "runs" / "all_curiosity" / "multirun")
    assert list(flat) == ["multirun"] and len(flat["multirun"]) == 2
    with pytest.raises(FileNotFoundError):
        load_runs(tmp_path / "runs" / "missing")


# ---------------------------------------------------------------------------------------------------------------
# U-shape score


def test_u_shape_high_for_u_and_zero_for_monotone():
    for seed in range(3):
        r = u_shape_score(_u_curve(seed=seed))
        assert r.accepted and r.score > 0.6, r
        i_l, i_m, i_r = r.indices
        assert i_l < i_m < i_r
        assert abs(i_m - 0.55 * 2000) < 0.05 * 2000  # the valley is found where it is
        assert abs(i_l - 0.3 * 2000) < 0.05 * 2000
    t = np.linspace(0, 1, 2000)
    rng = np.random.default_rng(0)
    for curve in (t, 1 - t, np.sqrt(t) + rng.normal(0, 0.02, t.size), 0.5 + rng.normal(0, 0.001, t.size) * 0):
        r = u_shape_score(curve)
        assert r.score == 0.0 and not r.accepted and r.indices is None
    assert u_shape_score(np.ones(39)).reason == "too short"
    assert u_shape_score(np.r_[np.ones(3), np.zeros(40)]).reason == "too short"  # 43 -> 39 after burn-in


def test_u_shape_gates():
    t = np.linspace(0, 1, 2000)
    # a ramp, then a plateau with a dip: 1% of the range is below the 3% depth gate, 5% passes it
    dipped = np.minimum(1.0, t / 0.25) - 0.01 * np.exp(-(((t - 0.5) / 0.05) ** 2))
    r = u_shape_score(dipped)
    assert r.reason == "too shallow" and 0.0 < r.depth < 0.03 and r.score == 0.0 and r.indices is None
    assert u_shape_score(np.minimum(1.0, t / 0.25) - 0.05 * np.exp(-(((t - 0.5) / 0.05) ** 2))).accepted
    # the gates cut exactly at their thresholds
    u = _u_curve()
    ok = u_shape_score(u)
    assert ok.accepted
    assert u_shape_score(u, min_depth=ok.depth + 1e-3).reason == "too shallow"
    assert u_shape_score(u, min_depth=ok.depth - 1e-3).accepted
    assert u_shape_score(u, min_width=ok.width + 1e-3).reason == "too narrow"
    assert u_shape_score(u, min_width=ok.width - 1e-3).score == pytest.approx(ok.score)
    # width = min(1, (min(i_min, n - i_min) / n) / 0.25), and the composite score
    edge = np.interp(t, [0, 0.1, 0.22, 1.0], [0.9, 0.95, 0.0, 1.0])  # the valley near the interior's left end
    r_edge = u_shape_score(edge)
    i_min = r_edge.i_valley - r_edge.burn_in
    assert r_edge.width == pytest.approx(min(i_min, r_edge.n - i_min) / r_edge.n / 0.25) and r_edge.width < 1
    for res in (ok, r_edge):
        assert res.score == pytest.approx(np.clip(0.6 * res.improvement + 0.25 * res.depth + 0.15 * res.width, 0, 1))


def test_u_shape_rejects_bad_input():
    with pytest.raises(ValueError, match="non-finite"):
        u_shape_score(np.r_[np.ones(50), np.nan])
    with pytest.raises(ValueError, match="1-D"):
        u_shape_score(np.ones((50, 2)))


# ---------------------------------------------------------------------------------------------------------------
# Welch


def test_welch_matches_scipy_and_one_tailed_conversion():
    rng = np.random.default_rng(0)
    a, b = rng.normal(0.5, 0.1, 10), rng.normal(0.3, 0.2, 12)
    w = welch_test(a, b)
    ref = ttest_ind(a, b, equal_var=False)
    assert w.t == pytest.approx(ref.statistic) and w.p_two_sided == pytest.approx(ref.pvalue)
    assert w.df == pytest.approx(ref.df)
    assert w.t > 0 and w.p_one_sided == pytest.approx(ref.pvalue / 2)
    assert w.p_one_sided == pytest.approx(ttest_ind(a, b, equal_var=False, alternative="greater").pvalue)
    # the other direction: t < 0 gives 1 - p/2
    w2 = welch_test(b, a)
    assert w2.t < 0 and w2.p_one_sided == pytest.approx(1 - ref.pvalue / 2)
    assert w2.p_one_sided == pytest.approx(ttest_ind(b, a, equal_var=False, alternative="greater").pvalue)
    # Welch's statistic, written out
    t = (a.mean() - b.mean()) / np.sqrt(a.var(ddof=1) / a.size + b.var(ddof=1) / b.size)
    assert w.t == pytest.approx(t)
    assert "Welch" in w.name and "Welch" in w.summary() and "ermutation" not in w.summary()
    with pytest.raises(ValueError, match="at least 2"):
        welch_test([0.5], [0.1, 0.2])


# ---------------------------------------------------------------------------------------------------------------
# PCA


def _factorised_latents(repeats: int = 8, seed: int = 0) -> CommandLatents:
    """Every one of the 180 goals ``repeats`` times: a balanced design, so the factors do not leak into each other."""
    rng = np.random.default_rng(seed)
    grid = np.array([(v, c, s) for v in range(6) for c in range(6) for s in range(5)] * repeats)
    verb, colour, shape = grid.T
    n = grid.shape[0]
    directions = np.linalg.qr(rng.normal(size=(16, 3)))[0].T  # three orthonormal directions in 16-D
    # verbs spread along one direction most, colours along another, shapes least
    points = (
        3.0 * np.outer(verb - 2.5, directions[0])
        + 1.5 * np.outer(colour - 2.5, directions[1])
        + 0.5 * np.outer(shape - 2.0, directions[2])
        + 0.3 * rng.normal(size=(n, 16))
    )
    return CommandLatents(points, verb, colour, shape, epoch=60000)


def test_pca_recovers_factors():
    latents = _factorised_latents()
    result = command_latent_pca(latents)
    assert result.projection.shape == (len(latents), 2)
    assert np.linalg.norm(result.projection) == pytest.approx(1.0)
    np.testing.assert_allclose(result.projection.mean(axis=0), 0, atol=1e-12)
    assert result.explained_variance_ratio[0] > result.explained_variance_ratio[1]
    keys, centres = result.centroids(("verb",))
    assert keys.ravel().tolist() == list(range(6))
    order = np.argsort(centres[:, 0])
    assert order.tolist() in (list(range(6)), list(range(5, -1, -1)))  # verbs ordered along PC1
    within = np.std(result.projection[latents.verb == 0, 0])
    assert np.min(np.diff(np.sort(centres[:, 0]))) > within  # neighbouring verbs separate along PC1
    _, colour_centres = result.centroids(("colour",))
    assert np.ptp(colour_centres[:, 1]) > 3 * np.ptp(colour_centres[:, 0])  # colours lie along PC2
    keys2, centres2 = result.centroids(("verb", "colour"))
    assert keys2.shape == (36, 2) and centres2.shape == (36, 2)
    # the centroid is the mean of the pair's points
    mask = (latents.verb == 2) & (latents.colour == 4)
    row = int(np.flatnonzero((keys2 == [2, 4]).all(axis=1))[0])
    np.testing.assert_allclose(centres2[row], result.projection[mask].mean(axis=0))
    # deterministic
    np.testing.assert_array_equal(command_latent_pca(latents).projection, result.projection)


def test_verb_order_agreement_tells_a_shared_order_from_a_broken_one():
    latents = _factorised_latents()
    pc1, pc2 = command_latent_pca(latents).order_agreement("verb", "colour")
    assert (pc1.component, pc2.component) == (1, 2) and len(pc1.correlations) == 15  # 6 colours, 15 pairs
    assert pc1.mean == pytest.approx(1.0) and pc1.lowest == pytest.approx(1.0)  # verbs lie along PC1 in every colour
    assert "verb order within each colour, PC1: mean Spearman 1.000" in pc1.summary()
    # the same points with the verbs' places shuffled differently in each colour: no order is shared
    rng = np.random.default_rng(1)
    shuffled = latents.verb.copy()
    for colour in range(6):
        mask = latents.colour == colour
        shuffled[mask] = rng.permutation(6)[latents.verb[mask]]
    broken = CommandLatents(latents.points, shuffled, latents.colour, latents.shape)
    pc1_broken, _ = command_latent_pca(broken).order_agreement("verb", "colour")
    assert abs(pc1_broken.mean) < 0.5 and pc1_broken.lowest < 0
    with pytest.raises(ValueError, match="two distinct names"):
        command_latent_pca(latents).order_agreement("verb", "verb")
    one_verb = CommandLatents(latents.points, np.minimum(latents.verb, 1), latents.colour, latents.shape)
    with pytest.raises(ValueError, match="share three verb labels"):
        command_latent_pca(one_verb).order_agreement("verb", "colour")


def test_command_latents_validation_and_npz(tmp_path):
    latents = _factorised_latents(repeats=1)
    latents.save(tmp_path / "lat.npz")
    back = CommandLatents.load(tmp_path / "lat.npz")
    np.testing.assert_array_equal(back.points, latents.points)
    assert back.epoch == 60000
    with pytest.raises(ValueError, match="colour label 6"):
        CommandLatents(latents.points, latents.verb, np.full(180, 6), latents.shape)
    with pytest.raises(ValueError, match="shape"):
        CommandLatents(latents.points, latents.verb[:10], latents.colour, latents.shape)
    with pytest.raises(ValueError, match="NaN"):
        CommandLatents(np.full((180, 16), np.nan), latents.verb, latents.colour, latents.shape)


def test_write_embedding_to_tensorboard(tmp_path):
    latents = _factorised_latents(repeats=1)
    write_embedding(tmp_path / "tb", latents, tag="command")
    metadata = list((tmp_path / "tb").rglob("metadata.tsv"))
    assert len(metadata) == 1
    lines = metadata[0].read_text().splitlines()
    assert lines[0].split("\t") == ["verb", "colour", "shape", "goal"]
    assert len(lines) == 181
    first = Goal(int(latents.verb[0]), int(latents.colour[0]), int(latents.shape[0]))
    assert lines[1].split("\t")[3] == first.text
    assert (tmp_path / "tb" / "projector_config.pbtxt").is_file()


# ---------------------------------------------------------------------------------------------------------------
# Figures and planning error


def test_imagined_vision_error():
    rng = np.random.default_rng(0)
    real = rng.random((5, 4, 16, 16))
    imagined = real.copy()
    imagined[2] += 0.1
    imagined[4, 3] = 0.0
    err = imagined_vision_error(imagined, real)
    assert err.shape == (5,)
    np.testing.assert_allclose(err[[0, 1, 3]], 0.0)
    assert err[2] == pytest.approx(0.01)
    assert err[4] == pytest.approx(np.mean(real[4, 3] ** 2) / 4)
    assert imagined_vision_error(imagined, real, channels=[0, 1, 2])[4] == pytest.approx(0.0)
    with pytest.raises(ValueError, match="differ in shape"):
        imagined_vision_error(imagined[:3], real)
    with pytest.raises(ValueError, match=r"\[steps, 4, H, W\]"):
        imagined_vision_error(real[:, :3], real[:, :3])


def test_figures_headless(tmp_path):
    import matplotlib

    backend = matplotlib.get_backend()
    runs = [load_run(_fake_run(tmp_path / f"r{i}", seed=i, epochs=400, exceptions="swap")) for i in range(2)]
    cond = condition_curves(runs, name="demo", window=50, exception_window=100)
    written = save_figure(plot_learned_vs_unlearned(cond), tmp_path / "out" / "success")
    curves = [cond.seeds[i].exception for i in range(2)]
    results = [u_shape_score(c) for c in curves]
    written += save_figure(
        plot_exception_curves(curves, curves, exception_results=results, control_results=results),
        tmp_path / "out" / "exc",
    )
    written += save_figure(plot_u_scores([0.5, 0.6], [0.1, 0.0], welch_test([0.5, 0.6], [0.1, 0.0])), tmp_path / "u")
    written += save_figure(
        plot_command_pca(command_latent_pca(_factorised_latents(repeats=2)), highlight=[Goal(0, 4, 0)]), tmp_path / "p"
    )
    rng = np.random.default_rng(0)
    truth = rng.random((6, 4, 16, 16))
    views = (rng.random((6, 32, 32, 3)) * 255).astype(np.uint8)
    written += save_figure(
        plot_mental_planning(truth, truth * 0.9, views, title="touch the top yellow pillar", show_depth=True),
        tmp_path / "plan",
    )
    assert len(written) == 10
    for path in written:
        assert path.stat().st_size > 1000
        assert path.read_bytes()[:4] in (b"\x89PNG", b"<?xm")
    assert matplotlib.get_backend() == backend  # no backend switch, no pyplot state


def test_cli_figures_and_u_shape(tmp_path, capsys):
    root = tmp_path / "runs"
    for i in range(3):
        _fake_run(root / "exceptions" / f"seed{i}", seed=10 + i, epochs=1500, exceptions="swap", exc_frac=0.3)
        _fake_run(root / "pseudo_exceptions" / f"seed{i}", seed=20 + i, epochs=1500, exceptions="control", exc_frac=0.3)
    _factorised_latents(repeats=1).save(root / "exceptions" / "seed0" / "command_latents_epoch60000.npz")
    rng = np.random.default_rng(0)
    truth = rng.random((4, 4, 16, 16))
    save_planning_arrays(root / "exceptions" / "seed0" / "mental_planning.npz", truth=truth, imagined=truth * 0.5)

    out = tmp_path / "figs"
    args = ["figures", "--runs", str(root), "--out", str(out), "--window", "100", "--exception-window", "150"]
    assert main([*args, "--u-window", "150", "--formats", "png"]) == 0
    printed = capsys.readouterr().out
    names = {p.name for p in out.iterdir()}
    expected = {
        "success_exceptions.png",
        "success_pseudo_exceptions.png",
        "unlearned_by_condition.png",
        "learned_by_condition.png",
        "combined_by_condition.png",
        "exception_curves.png",
        "u_shape_scores.png",
        "u_shape.json",
    }
    assert expected <= names
    assert any(n.startswith("pca_") for n in names) and any(n.startswith("planning_") for n in names)
    assert "one-tailed Welch t-test" in printed
    report = json.loads((out / "u_shape.json").read_text())
    exc_scores = [r["score"] for r in report["exceptions"]]
    ctrl_scores = [r["score"] for r in report["pseudo_exceptions"]]
    assert min(exc_scores) > max(ctrl_scores)  # the swapped robots show the U, the controls do not
    assert report["welch"]["p_one_sided"] < 0.05

    code = main(
        [
            "u-shape",
            "--exceptions",
            str(root / "exceptions"),
            "--control",
            str(root / "pseudo_exceptions"),
            "--window",
            "150",
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "seed0" in printed and "p (one-tailed)" in printed

    assert main(["pca", "--latents", str(root / "exceptions/seed0/command_latents_epoch60000.npz"), "--out",
                 str(tmp_path / "pca"), "--formats", "png", "--highlight", "watch magenta pillar"]) == 0  # fmt: skip
    assert (tmp_path / "pca" / "command_pca.png").is_file()
    assert main(["planning", "--arrays", str(root / "exceptions/seed0/mental_planning.npz"), "--out",
                 str(tmp_path / "plan"), "--formats", "png"]) == 0  # fmt: skip
    assert "mean" in capsys.readouterr().out
    assert main(["u-shape", "--exceptions", str(tmp_path / "none"), "--control", str(root)]) == 2
    # a run that has written only its header is skipped by `figures` and named by the library
    empty = tmp_path / "fresh" / "cond" / "seed0"
    empty.mkdir(parents=True)
    (empty / "episodes.csv").write_text(",".join(EPISODE_COLUMNS) + "\n")
    assert main(["figures", "--runs", str(tmp_path / "fresh"), "--out", str(tmp_path / "f2")]) == 2
    assert "has no rows yet" in capsys.readouterr().out
    with pytest.raises(ValueError, match="without episodes"):
        condition_curves(load_runs(tmp_path / "fresh"))


def test_without_the_analysis_extra_the_tool_says_what_to_install_in_one_line(tmp_path: Path) -> None:
    """matplotlib hidden (a stand-in package that fails to import): ``python -m torchrl_cdd.analysis --help`` stops
    with one line naming the missing package and the extra (exit 2, no traceback); importing the package raises a
    ModuleNotFoundError that says the same."""
    import os
    import subprocess
    import sys

    fake = tmp_path / "matplotlib"
    fake.mkdir()
    (fake / "__init__.py").write_text('raise ImportError("hidden by the test")\n')
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    cli = subprocess.run(
        [sys.executable, "-m", "torchrl_cdd.analysis", "--help"], capture_output=True, text=True, env=env, timeout=300
    )
    lines = cli.stderr.splitlines()
    assert cli.returncode == 2 and "Traceback" not in cli.stderr, cli.stderr
    assert lines == [
        "error: torchrl_cdd.analysis needs the 'analysis' extra, and matplotlib is not installed: "
        'pip install -e ".[analysis]" in a clone (or "<wheel>[analysis]")'
    ]
    imported = subprocess.run(
        [sys.executable, "-c", "import torchrl_cdd.analysis"], capture_output=True, text=True, env=env, timeout=300
    )
    assert imported.returncode == 1
    assert "ModuleNotFoundError: torchrl_cdd.analysis needs the 'analysis' extra" in imported.stderr


# ---------------------------------------------------------------------------------------------------------------
# Committed runs (gzip-compressed episodes), the per-verb table, the paper's marks


def test_a_gzip_compressed_run_reads_as_its_plain_file(tmp_path):
    import gzip
    import shutil

    from torchrl_cdd.analysis.curves import load_run

    plain = _fake_run(tmp_path / "plain" / "seed0", seed=3, epochs=80)
    packed = tmp_path / "packed" / "seed0"
    packed.mkdir(parents=True)
    with (plain / "episodes.csv").open("rb") as src, gzip.open(packed / "episodes.csv.gz", "wb") as dst:
        shutil.copyfileobj(src, dst)
    a, b = load_run(plain).episodes, load_run(packed).episodes
    assert len(a) == len(b) and all(np.array_equal(getattr(a, c), getattr(b, c)) for c in EPISODE_COLUMNS)
    assert list(load_conditions(tmp_path)) == ["packed", "plain"]


def test_verb_rates_count_the_last_block_and_the_last_sweep():
    from torchrl_cdd.analysis.curves import Run
    from torchrl_cdd.analysis.verbs import verb_rates, verb_table

    rows = [
        {"epoch": 1, "phase": "train", "verb": 0, "success": 1},  # before the last block: left out
        {"epoch": 8, "phase": "train", "verb": 0, "success": 1},
        {"epoch": 9, "phase": "train", "verb": 0, "success": 0},
        {"epoch": 9, "phase": "train", "verb": 0, "success": 1, "is_exception": 1},  # an exception goal: left out
        {"epoch": 10, "phase": "train", "verb": 5, "success": 1},
        {"epoch": 5, "phase": "sweep_deterministic", "verb": 5, "split": "test", "success": 1},  # an older sweep
        {"epoch": 10, "phase": "sweep_deterministic", "verb": 5, "split": "test", "success": 0},
        {"epoch": 10, "phase": "sweep_deterministic", "verb": 5, "split": "test", "success": 1},
        {"epoch": 10, "phase": "sweep_deterministic", "verb": 0, "split": "train", "success": 1},  # learned: no
        {"epoch": 10, "phase": "sweep_stochastic", "verb": 0, "split": "test", "success": 1},  # stochastic: no
    ]
    run = Run(path=Path("run"), name="run", episodes=_episodes(rows))
    rates = verb_rates(run, block=3)
    assert rates.last_epoch == 10 and rates.sweep_epoch == 10
    assert rates.learned == {VERBS[0]: (1, 2), VERBS[5]: (1, 1)}
    assert rates.unlearned == {VERBS[5]: (1, 2)}
    table = verb_table({"fast": [run, run]}, block=3)
    assert f"| fast | 2 (epochs 10; sweeps at 10) | {VERBS[0]} | 50 % (50-50) | – |" in table
    assert f"| fast |  | {VERBS[5]} | 100 % (100-100) | 50 % (50-50) |" in table
    assert "| fast |  | all | 67 % (67-67) | 50 % (50-50) |" in table
    assert "| one |  | all | 67 % | 50 % |" in verb_table({"one": [run]}, block=3)  # one robot: no range
    with pytest.raises(ValueError, match="block"):
        verb_rates(run, block=0)


def test_the_paper_marks_are_drawn_where_asked():
    from torchrl_cdd.analysis.curves import Band
    from torchrl_cdd.analysis.figures import PAPER_UNLEARNED, plot_success_curves

    band = Band(np.arange(3), np.zeros(3), np.zeros(3), np.ones(3) * 0.1, 0.99, 2)
    fig = plot_success_curves({"fast": {"watch": band, "all": band}}, marks={"all": PAPER_UNLEARNED})
    watch, everything = fig.axes[:2]
    levels = sorted(line.get_ydata()[0] for line in everything.lines if line.get_linestyle() == ":")
    assert levels == sorted(PAPER_UNLEARNED.values()) and 85.1 in levels
    assert not [line for line in watch.lines if line.get_linestyle() == ":"]
    assert "85.1 %" in " ".join(t.get_text() for t in everything.texts)


def test_cli_figures_draws_only_the_named_conditions(tmp_path, capsys):
    for name in ("fast", "probes"):
        _fake_run(tmp_path / "runs" / name / "seed0", seed=0, epochs=120)
    out = tmp_path / "out"
    assert main(["figures", "--runs", str(tmp_path / "runs"), "--out", str(out), "--conditions", "fast",
                 "--paper-marks", "--formats", "png"]) == 0  # fmt: skip
    assert (out / "success_fast.png").is_file() and not (out / "success_probes.png").exists()
    assert "| fast |" in (out / "per_verb.md").read_text()
    capsys.readouterr()
    assert main(["figures", "--runs", str(tmp_path / "runs"), "--out", str(out), "--conditions", "nosuch"]) == 2
    assert "no condition 'nosuch'" in capsys.readouterr().err
    # an exception condition left out by --conditions is refused before anything is drawn or created
    fresh = tmp_path / "fresh"
    argv = ["figures", "--runs", str(tmp_path / "runs"), "--out", str(fresh), "--conditions", "fast"]
    assert main([*argv, "--exceptions", "probes"]) == 2
    assert "--exceptions 'probes' is not among the conditions drawn" in capsys.readouterr().err
    assert not fresh.exists()
    with pytest.raises(SystemExit):
        main(["plan", "--pretrained", "--goal", "watch red pole", "--out", str(fresh), "--threads", "0"])
    assert "argument --threads" in capsys.readouterr().err


def test_plan_takes_the_shipped_robot(tmp_path, capsys):
    assert main(["plan", "--pretrained", "--goal", "push right yellow cone", "--deterministic", "--max-steps", "2",
                 "--out", str(tmp_path), "--formats", "png"]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    assert printed.startswith('"push right yellow cone", epoch 10000: mental plan')
    assert (tmp_path / "mental_planning.png").is_file()
