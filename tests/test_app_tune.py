"""The app's Auto-tune folder through a real viser server: the robust constrained default, progress
and the live best-so-far path, the preview against the current gains on fresh runs (recomputed here
with quadsim), Take / Keep, undo with the link checkboxes, cancel, nominal-unconstrained, a failed
check named in the status line."""

import numpy as np
from apphelpers import settle, wait_for

import quadsim as q
from quadsim.simulation.batch import simulate_batch
from quadsim.studies.tune import PLANT_SPREAD_PCT, Constraints, check_constraints, plant_draws
from quadsim_app import tune as app_tune

RECOMMENDED = "robust-mean, constrained (recommended)"
MIRAGE = "nominal, unconstrained (the calm-world mirage)"


def short_hover(s, world: str | None = None) -> None:
    """A 2 s hover from a start off the goal: each tuning flies quickly."""
    p = s.panel.trajectory
    p.dropdown.value = next(label for label, n in p._by_label.items() if n == "hover")
    p.input("duration_s").value = 2.0
    p.start_stop.value = "custom"
    p.start.value = (0.3, -0.2, 0.8)
    if world is not None:
        s.panel.world.preset.value = world
    assert s.worker.wait_idle(600)  # a new world may load its kernel first
    settle(s)


def tune_to_preview(t, budget: str = "200", timeout: float = 300.0):
    t.budget.value = budget
    t.start()
    assert t.job is not None
    wait_for(lambda: t.job is None, timeout, "the tuning and its check to finish")
    assert t.preview is not None, t.status.content
    return t.preview


def test_the_default_is_robust_constrained_and_flies_in_a_calm_world(tab):
    _, s = tab
    t = s.tune
    assert t.objective.value == RECOMMENDED and t.choice == ("robust-mean", True)
    assert t.objective.options == (RECOMMENDED, "robust-p95, constrained", "nominal, constrained", MIRAGE)
    hint = t.objective.hint
    assert "PLANT_SPREAD_PCT" in hint and "random streams" in hint
    assert all(f"±{v:g} %" in hint for v in PLANT_SPREAD_PCT.values())
    short_hover(s)
    assert s.panel.scenario().disturbance.calm
    res = tune_to_preview(t).result  # no refusal: the robust objective draws plants in a calm world too
    assert res.objective == "robust-mean" and res.constrained and res.runs == app_tune.ROBUST_RUNS


def test_the_preview_holds_both_gain_sets_as_quadsim_computes_them_and_take_applies(tab):
    client, s = tab
    short_hover(s, "indoor")
    sc = s.panel.scenario()
    before = sc.gains
    t = s.tune
    seen, drawn = [], []
    show_best = t._on_best

    def spy(result, r):  # the best-so-far flights, and whether their path was drawn
        seen.append(result)
        show_best(result, r)
        drawn.append("autotune" in s.scene._run_nodes)

    t._on_best = spy
    t.budget.value = "200"
    t.start()
    assert t.job is not None and t.progress.visible and t.cancel_button.visible and not t.take_button.visible
    wait_for(lambda: t.job is None, 300, "the tuning and its check to finish")
    p = t.preview
    res = t.last
    assert p is not None and p.result is res and p.error is None and not p.cancelled
    assert 200 - 22 < res.evaluations <= 200 and res.best_cost < res.start_cost and res.constrained
    assert seen and all(drawn) and seen[-1].scenario.gains == res.best_gains  # the result's own path last
    # the sliders and the run on screen have not changed
    settle(s)
    assert s.panel.controller.gains() == before and s.shown.scenario.gains == before
    assert t.take_button.visible and t.keep_button.visible and t.table.visible and not t.undo_button.visible
    assert "sliders are unchanged" in t.status.content and res.message in t.table.content

    # the same numbers, recomputed with quadsim: fresh seeds for the world and the plants
    world = sc.disturbance.with_(seed=sc.disturbance.seed + 987_654)  # quadsim.studies.tune.FRESH_SEED
    plants = plant_draws(sc.vehicle, 32, seed=987_654)
    assert world.random and world.seed != sc.disturbance.seed
    runs = {before: [], res.best_gains: []}
    for k, v in enumerate(plants):
        b = simulate_batch(sc.with_(vehicle=v, controller_vehicle=sc.design_vehicle, disturbance=world),
                           gains=[before, res.best_gains], run_indices=[k, k])
        runs[before].append(b.metrics[0])
        runs[res.best_gains].append(b.metrics[1])
    want_rows = []
    for side, g in ((p.current, before), (p.tuned, res.best_gains)):
        ms = runs[g]
        assert side.gains == g and side.runs == tuple(ms)
        status = np.array([m.status for m in ms])
        mse = np.where(status == "diverged", np.inf, [m.mse_m2 for m in ms])  # a crash is an infinite error
        share = float(np.mean([m.rotor_limit_fraction for m in ms]))
        stats = {"mean_mse_m2": float(np.mean(mse)), "p95_mse_m2": float(np.percentile(mse, 95, method="higher")),
                 "mean_flown_mse_m2": float(np.mean(mse[status != "diverged"])),
                 "success_share": float(np.mean(status != "diverged")),
                 "reached_goal_share": float(np.mean(status == "reached_goal")), "rotor_limit_share": share}
        f = side.fresh
        assert f is not None and {k: getattr(f, k) for k in stats} == stats  # exactly
        ok, _, msgs, margins = check_constraints(sc.with_(gains=g), Constraints(), rotor_limit_share=share)
        assert side.margins == margins and side.feasible == ok and side.violations == tuple(msgs)
        loops = {k: m for k, m in margins.items() if k not in ("closed_loop", "rotor_limit_share")}
        disk = min(loops, key=lambda k: loops[k]["disk_margin"])
        delay = min(loops, key=lambda k: loops[k]["dm_s"] / loops[k]["dm_required_s"])
        want_rows.append([f"{loops[disk]['disk_margin']:.3g} ({disk})",
                          f"{loops[delay]['dm_s'] / loops[delay]['dm_required_s']:.3g} ({delay})",
                          "yes" if margins["closed_loop"]["stable"] else "**no**",
                          f"{stats['mean_mse_m2']:.4g}", f"{stats['p95_mse_m2']:.4g}",
                          f"{stats['mean_flown_mse_m2']:.4g}", f"{100 * stats['success_share']:.3g} %",
                          f"{100 * stats['reached_goal_share']:.3g} %", f"{100 * share:.3g} %"])
    rows = p.rows()
    assert [r[1] for r in rows] == want_rows[0] and [r[2] for r in rows] == want_rows[1]
    assert [r[0] for r in rows][3:5] == ["MSE mean [m²] (a crash: ∞)", "MSE p95 [m²]"]
    shown = wait_for(lambda: [w["props"]["_markdown"] for w in client.widgets.values()
                              if "Tuned vs current" in str(w["props"].get("_markdown", ""))], 20, "the table")
    for what, cur, tun in rows:  # what the tab shows
        assert any(f"| {what} | {cur} | {tun} |" in md for md in shown)

    t.take()
    wait_for(lambda: s.panel.controller.gains() == res.best_gains)  # the sliders hold the result
    wait_for(lambda: s.shown is not None and s.shown.scenario.gains == res.best_gains, 60)
    assert "autotune" not in s.scene._run_nodes  # the result replaces the tuner's path
    assert t.undo_button.visible and "Undo goes back" in t.status.content
    assert not t.take_button.visible and not t.keep_button.visible and not t.table.visible and t.preview is None
    t.undo()
    wait_for(lambda: s.panel.controller.gains() == before)
    wait_for(lambda: s.shown.scenario.gains == before, 60)


def test_keep_leaves_the_gains_and_a_new_start_drops_a_preview(tab):
    _, s = tab
    short_hover(s)
    t = s.tune
    before = s.panel.controller.gains()
    t.objective.value = "nominal, constrained"
    tune_to_preview(t)
    assert t.last.objective == "nominal" and t.last.constrained
    t.budget.value = "2000"
    t.start()  # a new auto-tune drops the pending preview at once
    assert t.preview is None and not t.take_button.visible and not t.table.visible and t.job is not None
    t.cancel()
    wait_for(lambda: t.job is None, 120)
    assert t.preview is not None and t.last.stopped and "cancelled" in t.status.content
    t.keep()
    assert t.preview is None and not t.take_button.visible and not t.keep_button.visible
    assert not t.undo_button.visible and "kept the current gains" in t.status.content
    wait_for(lambda: "autotune" not in s.scene._run_nodes)
    settle(s)
    assert s.panel.controller.gains() == before and s.shown.scenario.gains == before


def test_nominal_unconstrained_runs_unconstrained_and_take_then_undo_restores_gains_and_links(tab):
    _, s = tab
    short_hover(s)
    c = s.panel.controller
    (link, _), = c.controllers["pd"].links
    link.value = False  # the tuner may set roll and pitch apart
    settle(s)
    before, links = c.gains(), c.links("pd")
    assert links == {"Link roll & pitch": False}
    t = s.tune
    t.objective.value = MIRAGE
    p = tune_to_preview(t)
    assert t.choice == ("nominal", False) and not p.result.constrained and p.result.feasible
    assert "unconstrained" in t.table.content
    t.take()
    tuned = p.result.best_gains
    wait_for(lambda: c.gains() == tuned)
    link.value = True  # linking copies roll onto pitch: neither gains nor link are what was there
    wait_for(lambda: c.links("pd") == {"Link roll & pitch": True} and c.gains() != tuned)
    t.undo()
    wait_for(lambda: c.gains() == before)
    assert c.links("pd") == links  # exactly what was there
    wait_for(lambda: s.shown.scenario.gains == before, 60)


def test_cancel_during_the_tuning_still_checks_the_best_so_far(tab):
    _, s = tab
    short_hover(s)
    t = s.tune
    before = s.panel.controller.gains()
    t.objective.value = "nominal, constrained"
    t.budget.value = "2000"
    t.start()
    wait_for(lambda: t.last is not None and t.last.evaluations > 1, 60)
    t.cancel()
    wait_for(lambda: t.job is None, 120)
    p = t.preview
    assert t.last.stopped and t.last.evaluations < 2000 and "cancelled" in t.status.content
    assert p is not None and not p.cancelled and p.tuned.fresh is not None and p.current.fresh is not None
    assert s.panel.controller.gains() == before
    t.take()
    wait_for(lambda: s.panel.controller.gains() == t.last.best_gains)
    assert isinstance(s.panel.controller.gains(), q.PDGains)


def test_cancel_during_the_check_skips_it_and_keeps_the_margins(tab, monkeypatch):
    _, s = tab
    short_hover(s)
    t = s.tune
    monkeypatch.setattr(app_tune, "PREVIEW_RUNS", 5000)  # a check long enough to cancel in
    t.objective.value = "nominal, constrained"
    t.budget.value = "200"
    t.start()
    wait_for(lambda: t._checking and "fresh runs" in t.status.content, 120, "the check to start")
    t.cancel()
    wait_for(lambda: t.job is None, 60)
    p = t.preview
    assert p is not None and p.cancelled and p.current.fresh is None and p.tuned.fresh is None
    assert p.tuned.worst_disk is not None and "skipped" in t.status.content and t.take_button.visible


def test_a_failed_check_is_named_and_the_folder_is_free(tab, monkeypatch):
    _, s = tab
    short_hover(s)
    t = s.tune
    before = s.panel.controller.gains()
    monkeypatch.setattr(app_tune, "PREVIEW_RUNS", -1)  # plant_draws refuses a negative count: a real failure
    t.objective.value = "nominal, constrained"
    p = tune_to_preview(t)
    assert p.error is not None and t.status.content.startswith("⚠") and "failed" in t.status.content
    assert p.current.fresh is None and "—" in t.table.content
    assert t.job is None and not t.start_button.disabled and not t.progress.visible
    assert s.panel.controller.gains() == before
    monkeypatch.undo()
    p = tune_to_preview(t)  # the next run goes through
    assert p.error is None and p.tuned.fresh is not None


def test_a_tuned_gains_file_brings_its_world(tab):
    """`quadsim tune -o` writes the [disturbance] it tuned under; loading the file in the app sets
    the Disturbances folder to it (and a world the folder cannot show is refused, named)."""
    from quadsim.files import gains_to_toml

    client, s = tab
    world = q.Disturbance.preset("indoor").with_(seed=5)
    gains = q.PDGains(kp_pos=(7.0, 9.0, 18.5))
    client.upload(s.files.load_button, "robust.toml", gains_to_toml(gains, disturbance=world).encode())
    wait_for(lambda: s.shown is not None and s.shown.scenario.gains == gains, 30)
    assert s.panel.scenario().disturbance == world and s.shown.scenario.disturbance == world
    odd = world.with_(turbulence=q.Turbulence("light", update_s=0.02))
    client.upload(s.files.load_button, "odd.toml", gains_to_toml(q.PDGains(), disturbance=odd).encode())
    wait_for(lambda: s.error is not None and "disturbance.turbulence" in s.error, 30)
    assert s.panel.scenario().disturbance == world  # nothing changed

