"""Arrow keys on a focused slider must move the slider, not the 3D camera.

viser's camera listens for arrow keys (and W/A/S/D/Q/E) on `document` and ignores them only when
the event comes from an <input>, <textarea> or <select>. A Mantine slider's thumb is a
<div role="slider">, so an arrow key on a focused slider also rotated and zoomed the camera.

viser offers no switch for this, so the page gets one small listener on React's root element: it
runs after React has handled the key (React listens on that same element and registered first), so
the slider still moves; it then stops the event before it bubbles on to `document`, where the
camera listens. The listener is added by an <img> whose `onerror` runs once per page (an HTML
element cannot carry a <script>; viser renders `gui.add_html` content as innerHTML)."""

_JS = ("if(!window.__quadsimSliderKeys){window.__quadsimSliderKeys=1;"
       "var r=document.getElementById('root')||document.body;"
       "r.addEventListener('keydown',function(e){var t=e.target;"
       "if(t&&t.closest&&t.closest('[role=slider]')&&"
       "/^(Arrow(Up|Down|Left|Right)|Page(Up|Down)|Home|End|[wasdqeWASDQE])$/.test(e.key)){e.stopPropagation();}});}")

KEYBOARD_FIX_HTML = f'<img alt="" src="data:image/gif;base64," style="display:none" onerror="{_JS}">'


# The Result folder stays in view while the panel below it scrolls (docs/internals.md §4.3): viser
# offers no pinned area, so a style rule makes the folder that holds this marker sticky at the top of
# the control panel's scroll area. Its ancestors up to that area clip instead of hiding their
# overflow (`overflow: hidden` would make each a scroll container of its own, and sticky would
# stick to that one, which never scrolls).
PIN_RESULT_MARKER = "quadsim-pinned-result"
PIN_RESULT_HTML = (
    f'<span class="{PIN_RESULT_MARKER}" style="display:none"></span><style>'
    f".mantine-ScrollArea-content div:has(.{PIN_RESULT_MARKER}){{overflow:clip!important}}"
    f".mantine-ScrollArea-content .mantine-Paper-root:has(.{PIN_RESULT_MARKER}){{position:sticky!important;"
    "top:10px;z-index:20;background:var(--mantine-color-body);box-shadow:0 2px 4px rgba(0,0,0,0.12)}"
    "</style>")
