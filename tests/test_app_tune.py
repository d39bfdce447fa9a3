"""The app's Auto-tune folder through a real viser server: progress, live best-so-far path, the
sliders holding the result, undo, cancel, and the robust objective needing a disturbance."""

import pytest
from apphelpers import wait_for

import quadsim as q


def test_auto_tune_shows_progress_holds_the_result_and_undoes(tab):
    _, s = tab
    before = s.panel.controller.gains()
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
    assert t.job is not None and t.progress.visible and t.cancel_button.visible
    wait_for(lambda: t.job is None, 120, "the tuning to finish")
    res = t.last
    assert 200 - 22 < res.evaluations <= 200 and res.best_cost < res.start_cost
    wait_for(lambda: s.panel.controller.gains() == res.best_gains)  # the sliders hold the result
    wait_for(lambda: s.shown is not None and s.shown.scenario.gains == res.best_gains)
    assert s.shown.metrics.mse_m2 == pytest.approx(res.best_mse_m2, rel=1e-12)
    assert seen and all(drawn) and seen[-1].metrics.mse_m2 >= res.best_mse_m2  # live, at most 4 per second
    assert "autotune" not in s.scene._run_nodes  # the result replaces the live path
    assert t.undo_button.visible and "Undo goes back" in t.status.content
    t.undo()
    wait_for(lambda: s.panel.controller.gains() == before)
    wait_for(lambda: s.shown.scenario.gains == before)


def test_cancel_keeps_the_best_so_far_and_robust_needs_a_world(tab):
    _, s = tab
    t = s.tune
    t.objective.value = "robust-mean"
    t.start()
    assert t.job is None and "needs a disturbance" in t.status.content
    t.objective.value = "nominal"
    t.budget.value = "2000"
    t.start()
    wait_for(lambda: t.last is not None and t.last.evaluations > 1, 60)
    t.cancel()
    wait_for(lambda: t.job is None)
    assert t.last.stopped and t.last.evaluations < 2000 and "cancelled" in t.status.content
    wait_for(lambda: s.panel.controller.gains() == t.last.best_gains)
    assert isinstance(s.panel.controller.gains(), q.PDGains)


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
