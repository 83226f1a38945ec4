# SPDX-License-Identifier: Apache-2.0
"""The viewer panel (issue 19): one rate control per emitter, labelled by its prim, that changes the emitter the
stepper runs; labels and status lines that fit the panel (no window needed: a stand-in for imgui)."""

from types import SimpleNamespace

from sphere_newton.scene import make_scene
from sphere_newton.viz.controller import ViewerController
from sphere_newton.viz.gl import fit_label


def test_one_rate_control_per_emitter_labelled_by_its_prim():
    scene = make_scene("waterfall", particles=1500, device="cpu")
    c = ViewerController("waterfall", particles=1500, device="cpu", scene_object=scene)
    rates = [k for k in c.controls() if k.group == "emitters"]
    assert [k.label for k in rates] == ["/World/Nozzle rate [m^3/s]"]
    (emitter,) = scene.stepper.emitters
    c.set(rates[0].key, 0.5 * emitter.rate)
    assert emitter._new_interval is not None  # the stepped emitter got the change


def test_replicated_emitters_name_their_world():
    scene = make_scene("waterfall", particles=1500, device="cpu", worlds=2)
    assert [e.name for e in scene.stepper.emitters] == ["/World/Nozzle (world 0)", "/World/Nozzle (world 1)"]


class _FakeImgui:
    """Text 7 px a character, a 300 px panel whose input fields take 42% of it."""

    def __init__(self):
        self.lines = []

    def get_content_region_avail(self):
        return SimpleNamespace(x=300.0)

    def calc_item_width(self):
        return 126.0

    def get_style(self):
        return SimpleNamespace(item_inner_spacing=SimpleNamespace(x=4.0))

    def calc_text_size(self, text):
        return SimpleNamespace(x=7.0 * len(text))

    def text_wrapped(self, text):
        self.lines.append(text)


def test_long_labels_go_above_their_field():
    imgui = _FakeImgui()
    assert fit_label(imgui, "CFL number", "cfl") == "CFL number" and imgui.lines == []
    label = "Bending compliance [1/(N m)]"
    assert fit_label(imgui, label, "cloth.bending_compliance") == "##cloth.bending_compliance"
    assert imgui.lines == [label]  # drawn whole, wrapped at the panel's edge
