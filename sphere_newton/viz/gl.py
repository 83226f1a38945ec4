# SPDX-License-Identifier: Apache-2.0
"""GLViewer: the interactive real-time viewer, on Newton's :class:`newton.viewer.ViewerGL` and its imgui panel.

``sphere-newton run SCENE --viewer gl`` opens it. The window is Newton's viewer, with its own camera controls
(see docs/viewer.md) and its Pause / Step / Reset row; this module adds a "sphere-newton" section to its side
panel (a ``"panel"`` UI callback, so it survives scene switches) and draws the fluid:

- particles as spheres coloured by speed, density or pressure (:mod:`sphere_newton.viz.fields`),
- the fluid surface: Newton's particle-surface extraction (:class:`newton.geometry.ParticleSurface`, marching
  cubes over a splatted density field),
- cloth as Newton's shaded triangle mesh, containers translucent,
- live plots of the density error, the pressure iterations and the step time.

Everything the panel changes goes through :class:`~sphere_newton.viz.controller.ViewerController`; this
module only draws. Needs Newton's viewer dependencies (``pip install sphere-newton[viewer]``: pyglet and
imgui-bundle) and an OpenGL 3.3 display (Mesa's llvmpipe under Xvfb works).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .controller import ViewerController, scene_names
from .fields import FIELDS, UNITS, field_colors, field_range, field_values
from .rerun import fluid_particle_mask

CONTAINER_OPACITY = 0.15
SURFACE_COLOR = (0.25, 0.5, 0.9)
PANEL_TITLE = "sphere-newton"
_RED = (1.0, 0.35, 0.3, 1.0)
_GREEN = (0.5, 0.9, 0.5, 1.0)


class GLViewer:
    """The viewer window around a :class:`ViewerController`.

    Args:
        controller: What runs (the scene and every parameter).
        width, height: Window size [px].
        viewer: A :class:`newton.viewer.ViewerGL` to draw into (default: a new window).
        remember_layout: Keep imgui's window layout in ``imgui.ini`` in the working directory, as Newton's
            viewer does (``False``: start from the default layout and write nothing, as the tests do).
    """

    def __init__(self, controller: ViewerController, width: int = 1440, height: int = 900, viewer=None,
                 remember_layout: bool = True):
        if viewer is None:
            from newton.viewer import ViewerGL

            viewer = ViewerGL(width=width, height=height, vsync=False)
        if not remember_layout and viewer.gui is not None and viewer.gui.is_available:
            viewer.gui.ui.io.set_ini_filename(None)
        self.viewer = viewer
        self.controller = controller
        self.panel_draws = 0  # how often the panel was drawn (the tests check the panel runs)
        self.panel_labels: list[str] = []  # the controls the panel showed last time
        self.widget_rects: dict[str, tuple[float, float, float, float]] = {}  # label -> x0, y0, x1, y1 [px]
        self._surface = None
        self._surface_mesh_logged = False
        self._scene_version = -1
        self._framed = None
        self._viewer_paused = None
        self._scene_choice = 0
        self._particles_text = 0
        self._edit: dict[str, object] = {}  # values being typed in the panel, per control key
        self._range_edit = None  # ((field, lo, hi) typed over, (min, max) typed)
        self.frame_count = 0
        viewer.register_ui_callback(self._draw_panel, position="panel")
        viewer.set_reset_callback(controller.reset)
        self._sync_model()

    # ------------------------------------------------------------------ main loop
    def run(self, max_frames: int | None = None) -> int:
        """Draw frames until the window is closed (or ``max_frames`` were drawn); returns the frames drawn."""
        n = 0
        while self.viewer.is_running() and (max_frames is None or n < max_frames):
            self.frame()
            n += 1
        return n

    def frame(self) -> None:
        """One viewer frame: take the run-state keys of Newton's viewer, step, draw."""
        c = self.controller
        self._sync_run_state()
        c.update()
        if c.scene_version != self._scene_version:
            self._sync_model()
        v = self.viewer
        v.begin_frame(c.sim_time)
        v.show_triangles = c.show_cloth
        v.log_state(c.scene.state)
        self._log_fluid()
        v.end_frame()
        self.frame_count += 1

    def _sync_run_state(self) -> None:
        """Newton's own Pause checkbox, Space and '.' keys drive the controller; the controller's state is then
        written back, so both show the same."""
        v, c = self.viewer, self.controller
        paused = v.is_paused()
        if self._viewer_paused is not None and paused != self._viewer_paused:
            c.set_paused(paused)
        if paused and v.should_step():  # '.' (or Newton's Step button) while paused
            c.request_step()
        v._paused = c.paused  # ViewerGL keeps its run state in this attribute (its own panel writes it)
        self._viewer_paused = c.paused

    def _sync_model(self) -> None:
        """Give Newton's viewer the (new) model, make containers translucent, frame the camera."""
        c = self.controller
        scene = c.scene
        v = self.viewer
        v.set_model(scene.model)
        v.show_particles = False  # the fluid is drawn here, coloured; cloth as triangles
        sph = getattr(scene.model, "sph", None)
        if scene.model.shape_count and sph is not None and getattr(sph, "container", None) is not None \
                and scene.model.shape_opacity is not None:
            opacity = scene.model.shape_opacity.numpy()
            opacity[sph.container.numpy() != 0] = CONTAINER_OPACITY
            scene.model.shape_opacity.assign(opacity)
        self._surface = None
        self._mask = fluid_particle_mask(scene.model) if scene.fluid is not None else None
        self._scene_version = c.scene_version
        names = scene_names()
        self._scene_choice = names.index(c.scene_name) if c.scene_name in names else 0
        self._particles_text = c.particles or (scene.fluid.fluid_count if scene.fluid is not None else 0)
        self._edit.clear()
        if c.scene_name != self._framed:  # a reset keeps the camera where the user put it
            self.frame_camera()
            self._framed = c.scene_name

    def frame_camera(self) -> None:
        """Look at the scene from the front and above: its containers, or its particles."""
        scene = self.controller.scene
        lo, hi = _scene_bounds(scene)
        offsets = self.viewer.world_offsets
        if offsets is not None and scene.model.world_count > 1:  # all the worlds, side by side
            o = offsets.numpy()
            lo, hi = lo + o.min(axis=0), hi + o.max(axis=0)
        center = 0.5 * (lo + hi)
        extent = float(np.max(hi - lo)) or 1.0
        cam = self.viewer.camera
        up = int(scene.model.up_axis)
        offset = np.zeros(3)
        side = (up + 2) % 3  # the camera stands off along this axis, a little to the right and above
        offset[side] = -1.5 * extent
        offset[(up + 1) % 3] = -0.6 * extent
        offset[up] = 0.7 * extent
        from pyglet.math import Vec3

        cam.pos = Vec3(*(center + offset))
        cam.look_at(Vec3(*center))
        # slide the view left by a fraction of the distance, so the scene sits right of the side panel
        right = np.array(cam.get_right(), dtype=float)
        shift = -0.15 * float(np.linalg.norm(offset)) * right
        cam.pos = Vec3(*(center + offset + shift))
        cam.set_pivot(Vec3(*(center + shift)))

    # ------------------------------------------------------------------ drawing the fluid
    def _log_fluid(self) -> None:
        c, v = self.controller, self.viewer
        scene = c.scene
        if scene.fluid is None or self._mask is None:
            v.log_points("/sph/fluid", None)  # hides what an earlier scene logged
            self._hide_surface()
            return
        mask = fluid_particle_mask(scene.model)  # lost particles are deactivated on the way
        q = scene.state.particle_q.numpy()[mask]
        offsets = self.viewer.world_offsets
        if offsets is not None and scene.model.world_count > 1 and scene.model.particle_world is not None:
            # several worlds: each at the place Newton's viewer lays its shapes out
            world = scene.model.particle_world.numpy()[mask]
            shift = offsets.numpy()[np.clip(world, 0, None)]
            q = q + np.where((world >= 0)[:, None], shift, 0.0).astype(np.float32)
        values = field_values(scene, c.color_mode, mask)
        lo, hi = c.color_range or field_range(scene, c.color_mode)
        colors = field_colors(values, lo, hi, c.colormap)
        radii = scene.model.particle_radius.numpy()[mask]
        device = scene.model.device
        v.log_points("/sph/fluid", wp.array(q, dtype=wp.vec3, device=device),
                     wp.array(radii, dtype=wp.float32, device=device), wp.array(colors, dtype=wp.vec3, device=device),
                     hidden=not c.show_points)
        if c.show_surface and len(q):
            self._log_surface(q, radii)
        else:
            self._hide_surface()

    def _log_surface(self, q: np.ndarray, radii: np.ndarray) -> None:
        scene = self.controller.scene
        device = scene.model.device
        if self._surface is None:
            from newton.geometry import ParticleSurface

            h = float(scene.fluid.spacing)
            self._surface = ParticleSurface(voxel_size=0.5 * h, kernel_radius=2.0 * h, smooth_lambda=0.5,
                                            mesh_smooth_iterations=2, device=device)
        mesh = self._surface.extract(wp.array(q, dtype=wp.vec3, device=device),
                                     wp.array(radii, dtype=wp.float32, device=device))
        verts, indices, normals = mesh.to_arrays()
        if verts is None:
            self._hide_surface()
            return
        self.viewer.log_mesh("/sph/surface", verts, indices, normals, color=SURFACE_COLOR, dynamic=True,
                             roughness=0.2)
        self._surface_mesh_logged = True
        self.surface_triangles = int(indices.shape[0] // 3)

    def _hide_surface(self) -> None:
        if self._surface_mesh_logged:
            obj = self.viewer.objects.get("/sph/surface")
            if obj is not None:
                obj.hidden = True

    # ------------------------------------------------------------------ the panel
    def _mark(self, imgui, labels: list[str], label: str) -> None:
        """Remember the widget just drawn: its label and where it is (imgui coordinates, y down)."""
        labels.append(label)
        lo, hi = imgui.get_item_rect_min(), imgui.get_item_rect_max()
        self.widget_rects[label] = (lo.x, lo.y, hi.x, hi.y)

    def _draw_panel(self, imgui) -> None:
        self.panel_draws += 1
        labels: list[str] = []
        c = self.controller
        imgui.set_next_item_open(True, imgui.Cond_.appearing)
        if not imgui.collapsing_header(PANEL_TITLE):
            self.panel_labels = labels
            return
        imgui.push_id("sphere_newton")
        imgui.push_item_width(imgui.get_content_region_avail().x * 0.42)  # room for the labels
        try:
            self._panel_run(imgui, c, labels)
            self._panel_scene(imgui, c, labels)
            self._panel_parameters(imgui, c, labels)
            self._panel_display(imgui, c, labels)
            self._panel_plots(imgui, c, labels)
        finally:
            imgui.pop_item_width()
            imgui.pop_id()
        self.panel_labels = labels

    def _panel_run(self, imgui, c: ViewerController, labels: list[str]) -> None:
        st = c.stats
        imgui.text_wrapped(f"{c.scene_name}: frame {st.frame}, t = {c.sim_time:.3f} s")
        line = f"step {1000.0 * st.step_time:.1f} ms"
        if c.scene.fluid is not None:
            line += f", {st.substeps} substeps, max speed {st.max_speed:.3g} m/s, {st.particles_lost} lost"
        imgui.text_wrapped(line)  # wrapped at the panel's edge, never cut
        run_label = "Run" if c.paused else "Pause"
        if imgui.button(run_label):
            c.toggle_pause()
        self._mark(imgui, labels, run_label)
        imgui.same_line()
        if imgui.button("Single step"):
            c.request_step()
        self._mark(imgui, labels, "Single step")
        imgui.same_line()
        if imgui.button("Reset##sn"):
            c.reset()
        self._mark(imgui, labels, "Reset")
        if c.message:
            imgui.push_text_wrap_pos(0.0)
            imgui.text_colored(imgui.ImVec4(*(_RED if c.message_is_error else _GREEN)), c.message)
            imgui.pop_text_wrap_pos()

    def _panel_scene(self, imgui, c: ViewerController, labels: list[str]) -> None:
        imgui.separator_text("Scene")
        names = scene_names()
        _, self._scene_choice = imgui.combo("Scene", self._scene_choice, names)
        self._mark(imgui, labels, "Scene")
        _, self._particles_text = imgui.input_int("Particles (0: default)", int(self._particles_text), 0, 0)
        self._mark(imgui, labels, "Particles")
        if imgui.button("Load scene"):
            n = int(self._particles_text)
            c.load_scene(names[self._scene_choice], particles=n if n > 0 else None)
        self._mark(imgui, labels, "Load scene")
        s = c.scene
        parts = []
        if s.fluid is not None:
            parts.append(f"{s.fluid.fluid_count} fluid particles ({s.fluid.config.method})")
        if s.cloth is not None:
            parts.append(f"{s.cloth.cloth_count} cloth vertices")
        if s.rigid is not None:
            parts.append(f"{s.model.body_count} bodies")
        imgui.text_wrapped(", ".join(parts) or "nothing to simulate")

    def _panel_parameters(self, imgui, c: ViewerController, labels: list[str]) -> None:
        controls = c.controls()
        enter = imgui.InputTextFlags_.enter_returns_true.value
        for group, title in (("fluid", "Fluid"), ("cloth", "Cloth"), ("emitters", "Emitters")):
            group_controls = [k for k in controls if k.group == group]
            if not group_controls:
                continue
            imgui.separator_text(title)
            for ctl in group_controls:
                value = c.get(ctl.key)
                label = fit_label(imgui, ctl.label, ctl.key)
                if ctl.kind == "choice":
                    i = ctl.choices.index(value)
                    changed, i = imgui.combo(label, i, list(ctl.choices))
                    if changed:
                        c.set(ctl.key, ctl.choices[i])
                elif ctl.kind == "bool":
                    changed, b = imgui.checkbox(label, bool(value))
                    if changed:
                        c.set(ctl.key, b)
                elif ctl.kind == "int":
                    typed = self._edit.get(ctl.key, int(value))
                    changed, typed = imgui.input_int(label, int(typed), 1, 10, enter)
                    self._edit[ctl.key] = typed
                    if changed:
                        c.set(ctl.key, typed)
                        self._edit.pop(ctl.key, None)
                else:
                    typed = self._edit.get(ctl.key, float(value))
                    changed, typed = imgui.input_double(label, float(typed), 0.0, 0.0, "%.5g", enter)
                    self._edit[ctl.key] = typed
                    if changed:  # Enter: apply (or be refused, and show the value in force again)
                        c.set(ctl.key, typed)
                        self._edit.pop(ctl.key, None)
                self._mark(imgui, labels, ctl.label)
                if ctl.help and imgui.is_item_hovered():
                    imgui.set_tooltip(ctl.help)

    def _panel_display(self, imgui, c: ViewerController, labels: list[str]) -> None:
        imgui.separator_text("Display")
        s = c.scene
        if s.fluid is not None:
            imgui.text("Colour by")
            for k, mode in enumerate(FIELDS):
                if k:
                    imgui.same_line()
                if imgui.radio_button(mode, c.color_mode == mode):
                    c.set_color_mode(mode)
                self._mark(imgui, labels, mode)
            lo, hi = c.color_range or field_range(s, c.color_mode)
            imgui.text_wrapped(f"{c.colormap}: {lo:.4g} .. {hi:.4g} {UNITS[c.color_mode]}")
            enter = imgui.InputTextFlags_.enter_returns_true.value
            # what is being typed, as long as the field and the range in force are the ones it was typed over
            typed = self._range_edit
            base = (c.color_mode, lo, hi)
            edit_lo, edit_hi = typed[1] if typed is not None and typed[0] == base else (lo, hi)
            changed_lo, edit_lo = imgui.input_double("Colour min", float(edit_lo), 0.0, 0.0, "%.4g", enter)
            self._mark(imgui, labels, "Colour min")
            changed_hi, edit_hi = imgui.input_double("Colour max", float(edit_hi), 0.0, 0.0, "%.4g", enter)
            self._mark(imgui, labels, "Colour max")
            self._range_edit = (base, (edit_lo, edit_hi))
            if changed_lo or changed_hi:  # Enter in either: apply both (or be refused)
                c.set_color_range(edit_lo, edit_hi)
                self._range_edit = None
            if c.color_range is not None:
                imgui.same_line()
                if imgui.button("Default range"):
                    c.set_color_range(None, None)
                    self._range_edit = None
            _, c.show_points = imgui.checkbox("Particles##show", c.show_points)
            self._mark(imgui, labels, "Show particles")
            imgui.same_line()
            _, c.show_surface = imgui.checkbox("Surface mesh", c.show_surface)
            self._mark(imgui, labels, "Surface mesh")
        if s.cloth is not None:
            _, c.show_cloth = imgui.checkbox("Cloth", c.show_cloth)
            self._mark(imgui, labels, "Cloth")

    def _panel_plots(self, imgui, c: ViewerController, labels: list[str]) -> None:
        imgui.separator_text("Plots")
        size = imgui.ImVec2(imgui.get_content_region_avail().x, 50.0)
        rows = [("step_time", "step time [ms]")]
        if c.scene.fluid is not None:
            rows = [("density_error", "density error [%]"), ("iterations", "pressure iterations")] + rows
        for key, title in rows:
            data = c.plot(key)
            last = f"{data[-1]:.3g}" if len(data) else "-"
            imgui.plot_lines(f"##{key}", data if len(data) else np.zeros(1, np.float32), 0,
                             f"{title}: {last}", 0.0, float(data.max()) * 1.1 + 1e-6 if len(data) else 1.0, size)
            self._mark(imgui, labels, title)

    # ------------------------------------------------------------------ screenshots
    def screenshot(self, path, render_ui: bool = True) -> np.ndarray:
        """Save what the window shows (with the panel) as a PNG; returns the ``(H, W, 3)`` image."""
        from PIL import Image

        image = self.viewer.get_frame(render_ui=render_ui).numpy()
        Image.fromarray(image).save(str(path))
        return image

    def close(self) -> None:
        self.viewer.close()


def fit_label(imgui, label: str, key: str) -> str:
    """The label to give an input widget: ``label`` itself when it fits beside the widget, else ``label`` is
    drawn on a line of its own above it (wrapped at the panel's edge) and the widget gets a hidden label."""
    room = imgui.get_content_region_avail().x - imgui.calc_item_width() - imgui.get_style().item_inner_spacing.x
    if imgui.calc_text_size(label).x <= room:
        return label
    imgui.text_wrapped(label)
    return f"##{key}"


def _scene_bounds(scene) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds of the scene's containers, else of its particles (world 0)."""
    boxes = []
    for ct in scene.containers:
        center = np.asarray(ct.center, dtype=float)
        half = np.full(3, float(ct.size)) if ct.kind == "sphere" else np.asarray(ct.size, dtype=float)
        boxes.append((center - half, center + half))
    if boxes:
        return np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)
    if scene.model.particle_count:
        q = scene.model.particle_q.numpy()
        lo, hi = q.min(axis=0), q.max(axis=0)
        up = int(scene.model.up_axis)
        lo[up] = min(lo[up], 0.0)  # down to the ground: what the particles fall onto is in view
        return lo, hi
    return -np.ones(3), np.ones(3)


def run_viewer(scene_name: str, particles: int | None = None, method: str | None = None, device=None,
               frames: int | None = None, paused: bool = False, width: int = 1440, height: int = 900, scene=None,
               builder=None) -> int:
    """Open the viewer on a scene and run it until the window closes (or ``frames`` frames); returns 0.

    ``scene``: the first scene, already built; ``builder``: how scenes are built on reset and scene switch
    (see :class:`~sphere_newton.viz.controller.ViewerController`)."""
    controller = ViewerController(scene_name, particles=particles, method=method, device=device, paused=paused,
                                  scene_object=scene, builder=builder)
    app = GLViewer(controller, width=width, height=height)
    try:
        app.run(frames)
    finally:
        app.close()
    return 0


__all__ = ["GLViewer", "run_viewer"]
