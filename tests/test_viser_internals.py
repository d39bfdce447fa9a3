"""The private viser API the app uses (all of it behind app.viser_internals) is there, and does
what the app relies on. When a viser release moves any of it, this fails naming what moved."""

from __future__ import annotations

import threading
import time

import pytest
import viser
from apphelpers import wait_for
from headless import HeadlessClient

from quadsim_app import viser_internals as vi


@pytest.fixture(scope="module")
def server():
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


def connected(server, before: set):
    """(headless client, its ClientHandle on the server)."""
    c = HeadlessClient(server.get_port(), record=True)
    handle = wait_for(lambda: [h for cid, h in server.get_clients().items() if cid not in before], 20, "a client")[0]
    return c, handle


def test_every_private_part_used_is_there(server):
    assert vi.check() == [], f"viser {viser.__version__} moved: {vi.check()}"
    c, client = connected(server, set(server.get_clients()))
    try:
        missing = vi.check(client)
        assert missing == [], f"viser {viser.__version__} moved: {missing}"
        assert not vi.connection_closed(client)
    finally:
        c.close()
    wait_for(lambda: vi.connection_closed(client) or client.client_id not in server.get_clients(), 20,
             "the closed connection to be seen")


def test_intercepted_updates_arrive_in_order_and_pass_on(server):
    """The interceptor sees every update the tab sends, in order; passed on, viser applies it and
    runs the widget's callbacks; not passed on, the widget keeps its value; a write-back reaches
    the tab."""
    c, client = connected(server, set(server.get_clients()))
    try:
        slider = client.gui.add_slider("probe", 0.0, 10.0, 0.5, 1.0)
        seen, fired = [], []
        slider.on_update(lambda _e: fired.append(slider.value))

        def make(updates):
            async def handler(client_id, message):
                if updates.handle(message.uuid) is slider:
                    seen.append(message.updates["value"])
                    if message.updates["value"] == 9.5:  # refused: not applied, the old value sent back
                        updates.send_value(slider)
                        return
                await updates.apply(client_id, message)
            return handler

        vi.intercept_gui_updates(client, make)
        uid = vi.widget_id(slider)
        wait_for(lambda: uid in c.widgets, 20, "the slider at the client")
        values = [0.5 * i for i in range(1, 19)]
        for v in values:
            c.set_value(uid, v)
        wait_for(lambda: slider.value == values[-1], 20, "the last value")
        assert seen == values
        c.set_value(uid, 9.5)
        wait_for(lambda: len(seen) == len(values) + 1, 20, "the refused value at the interceptor")
        wait_for(lambda: c.widgets[uid]["value"] == values[-1], 20, "the write-back")
        assert slider.value == values[-1]
        wait_for(lambda: fired and fired[-1] == values[-1], 20, "the callbacks")
        assert not vi.widget_removed(slider)
        slider.remove()
        assert vi.widget_removed(slider)
    finally:
        c.close()


def test_updates_from_several_senders_each_end_on_their_last_value(server):
    """Four senders on one tab, one widget each, 200 values each from four threads at once: every
    widget ends on the last value its sender sent (viser applies a tab's updates in arrival order
    on its event loop)."""
    c, client = connected(server, set(server.get_clients()))
    try:
        sliders = [client.gui.add_slider(f"s{i}", 0.0, 1000.0, 0.25, 0.0) for i in range(4)]
        ids = [vi.widget_id(s) for s in sliders]
        wait_for(lambda: all(u in c.widgets for u in ids), 20, "the sliders at the client")
        lock = threading.Lock()  # one websocket: sends are serialised, their order between threads is not

        def sender(k: int) -> None:
            for i in range(200):
                with lock:
                    c.set_value(ids[k], 0.25 * ((i * 37 + k) % 800))
                if i % 50 == 0:
                    time.sleep(0.001)
            with lock:
                c.set_value(ids[k], 500.0 + k)

        threads = [threading.Thread(target=sender, args=(k,)) for k in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        wait_for(lambda: [s.value for s in sliders] == [500.0, 501.0, 502.0, 503.0], 30, "the last values")
    finally:
        c.close()
