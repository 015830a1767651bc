//! The render twin of a robot: the robot's own MJCF, compiled a second time
//! with only visual additions (a grid floor, a sky, lighting, the offscreen
//! buffer's size, the camera's scale), into which a simulated state is
//! copied before each picture. The simulation's models are never touched,
//! so rendering costs nothing when it is not used, and the renderer (an EGL
//! context) is opened lazily, on the first picture.
//!
//! Visual additions change no `qpos` layout, so any state of the robot's
//! simulated model (`qpos`, the same length) can be drawn by its twin.

use std::path::Path;

use mujoco_rs::prelude::*;
use mujoco_rs::renderer::{MjRenderer, RendererError};
use mujoco_rs::wrappers::mj_editing::{MjsBody, MjsGeom, MjtBuiltin, MjtMark};
use robocraft_env::sim;

use crate::camera::Camera;
use crate::error::{RenderError, Result};
use crate::image::RgbImage;

/// How the surroundings are drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Style {
    /// A light grid floor (0.1 m squares, darker lines every 0.2 m), a
    /// sky gradient and shadows: the pictures users see.
    Studio,
    /// The robot alone on black (no floor, no sky): every non-black pixel
    /// is the robot (tests, measurements).
    Plain,
}

/// Colour of robot geoms that have no colour of their own (MuJoCo's grey).
pub const ROBOT_RGBA: [f32; 4] = [0.55, 0.62, 0.74, 1.0];
/// Colour of highlighted (changed) geoms in comparisons.
pub const HIGHLIGHT_RGBA: [f32; 4] = [0.95, 0.55, 0.15, 1.0];

/// Half the side of the drawn floor (in reference heights) when the robot's
/// floor is an infinite plane (the simulation's floor is not changed).
pub const FLOOR_HALF_SIZE: f64 = 4.0;

/// Rendering quality: software rasterisation (llvmpipe) spends most of a
/// frame on multisampling and the shadow map.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    /// 4× multisampling, a 2048² shadow map, MuJoCo's default tessellation.
    Still,
    /// No multisampling, a 1024² shadow map, coarser cylinders: videos.
    Video,
}

/// Settings of a [`Scene`].
#[derive(Clone, Debug)]
pub struct SceneOptions {
    /// Picture width (pixels).
    pub width: u32,
    /// Picture height (pixels).
    pub height: u32,
    /// The surroundings.
    pub style: Style,
    /// The height (m) the camera scale is set by: the bundled design's
    /// standing head height, the same for all its morphologies.
    pub reference_height: f64,
    /// Bodies whose geoms are drawn in `HIGHLIGHT_RGBA.rs` (the changed link
    /// groups of a comparison).
    pub highlight_bodies: Vec<String>,
    /// Multisampling and shadow detail.
    pub quality: Quality,
    /// The height (m) every picture spans; `None`: the documented
    /// `VIEW_HEIGHT_FACTOR.rs` × `reference_height`. Videos
    /// of get-ups that travel far zoom out with it (see
    /// [`crate::video::fit_view_height`]); two scenes compared must agree.
    pub view_height: Option<f64>,
}

impl SceneOptions {
    /// 640 × 480, studio style, still quality, no highlights.
    pub fn new(reference_height: f64) -> Self {
        Self {
            width: 640,
            height: 480,
            style: Style::Studio,
            reference_height,
            highlight_bodies: Vec::new(),
            quality: Quality::Still,
            view_height: None,
        }
    }

    /// The height (m) pictures of these options span.
    pub fn view_height(&self) -> f64 {
        self.view_height
            .unwrap_or(crate::camera::VIEW_HEIGHT_FACTOR * self.reference_height)
    }

    fn check(&self) -> Result<()> {
        for (name, v) in [("width", self.width), ("height", self.height)] {
            if !(16..=4096).contains(&v) {
                return Err(RenderError::invalid(
                    name,
                    v,
                    "a picture is 16 to 4096 pixels wide and high",
                ));
            }
        }
        let h = self.reference_height;
        if !(h.is_finite() && h > 0.01 && h < 100.0) {
            return Err(RenderError::invalid(
                "reference height",
                h,
                "expected a robot height in metres (0.01 to 100)",
            ));
        }
        if let Some(v) = self.view_height
            && !(v.is_finite() && v >= 0.5 * h && v <= 100.0 * h)
        {
            return Err(RenderError::invalid(
                "view height",
                v,
                "expected 0.5 to 100 reference heights",
            ));
        }
        Ok(())
    }
}

/// A robot's render twin and its (lazily opened) offscreen renderer.
pub struct Scene {
    options: SceneOptions,
    data: MjData<Box<MjModel>>,
    renderer: Option<MjRenderer>,
    robot_geoms: Vec<usize>,
}

impl std::fmt::Debug for Scene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scene")
            .field("options", &self.options)
            .field("renderer_open", &self.renderer.is_some())
            .finish_non_exhaustive()
    }
}

impl Scene {
    /// The twin of the robot in the MJCF file `path` (a bundled robot's file
    /// or a morphology written by `robocraft morph` or a co-design run).
    pub fn from_file(path: &Path, options: SceneOptions) -> Result<Self> {
        let mut spec = sim::load_spec(path)?;
        Self::from_spec(&mut spec, &path.display().to_string(), options)
    }

    /// The twin of a loaded (possibly edited) spec; `spec` is changed.
    pub fn from_spec(spec: &mut MjSpec, source_name: &str, options: SceneOptions) -> Result<Self> {
        options.check()?;
        if !sim::has_floor(spec) {
            sim::add_floor(spec);
        }
        decorate(spec, &options);
        let mut model = sim::compile_spec(spec, source_name)?;
        {
            let vis = model.vis_mut();
            vis.global.orthographic = 1;
            vis.global.fovy = options.view_height() as f32;
            vis.global.offwidth = vis.global.offwidth.max(options.width as i32);
            vis.global.offheight = vis.global.offheight.max(options.height as i32);
            vis.headlight.ambient = [0.3, 0.3, 0.3];
            vis.headlight.diffuse = [0.35, 0.35, 0.35];
            vis.headlight.specular = [0.1, 0.1, 0.1];
            let (shadow, samples) = match options.quality {
                Quality::Still => (2048, 4),
                Quality::Video => (1024, 0),
            };
            vis.quality.shadowsize = shadow;
            vis.quality.offsamples = samples;
            if options.quality == Quality::Video {
                // Cylinders and capsules in 16 slices and 4 stacks (MuJoCo's
                // 28 and 16 cost wolfgang's 115 cylinders 2.4x the frame time).
                vis.quality.numslices = 16;
                vis.quality.numstacks = 4;
            }
            vis.map.znear = 0.01;
            vis.map.zfar = 50.0;
        }
        let robot_geoms = (0..model.ffi().ngeom as usize)
            .filter(|&g| model.geom_bodyid()[g] != 0)
            .collect();
        let mut data = MjData::new(Box::new(model));
        data.forward_kinematics();
        Ok(Self {
            options,
            data,
            renderer: None,
            robot_geoms,
        })
    }

    /// The settings it was made with.
    pub fn options(&self) -> &SceneOptions {
        &self.options
    }

    /// The twin's model.
    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// Sets the robot's configuration (a whole `qpos` of the robot's model)
    /// and computes its kinematics.
    pub fn set_qpos(&mut self, qpos: &[f64]) -> Result<()> {
        let nq = self.data.model().ffi().nq as usize;
        if qpos.len() != nq {
            return Err(RenderError::Model(format!(
                "a state of {} positions cannot be drawn by a model of {nq} (another robot's state?)",
                qpos.len()
            )));
        }
        if qpos.iter().any(|v| !v.is_finite()) {
            return Err(RenderError::Model(
                "the state to draw holds a non-finite position".into(),
            ));
        }
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.forward_kinematics();
        Ok(())
    }

    /// The lowest and highest z (m) of the robot's geoms' bounding boxes.
    pub fn robot_z_extent(&self) -> (f64, f64) {
        self.robot_extent_along([0.0, 0.0, 1.0])
    }

    /// The smallest and largest `u · p` over the corners of the robot's
    /// geoms' bounding boxes (`u` a unit vector: e.g. [`Camera::up`] gives
    /// the robot's extent in a picture's vertical, in m).
    pub fn robot_extent_along(&self, u: [f64; 3]) -> (f64, f64) {
        let model = self.data.model();
        let (xpos, xmat) = (self.data.geom_xpos(), self.data.geom_xmat());
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for &g in &self.robot_geoms {
            let aabb = model.geom_aabb()[g];
            let r = xmat[g];
            // The box's local axes in the world are the columns of r (row-major).
            let ru = [0, 1, 2].map(|k| r[k] * u[0] + r[3 + k] * u[1] + r[6 + k] * u[2]);
            let c = (0..3).map(|k| xpos[g][k] * u[k]).sum::<f64>()
                + (0..3).map(|k| ru[k] * aabb[k]).sum::<f64>();
            let half = (0..3).map(|k| ru[k].abs() * aabb[3 + k]).sum::<f64>();
            lo = lo.min(c - half);
            hi = hi.max(c + half);
        }
        (lo, hi)
    }

    /// Where the robot's root body (the trunk) is, (x, y, z) in m.
    pub fn trunk_position(&self) -> [f64; 3] {
        let model = self.data.model();
        let body = (1..model.ffi().nbody as usize)
            .find(|&b| model.body_parentid()[b] == 0)
            .unwrap_or(0);
        self.data.xpos()[body]
    }

    /// The camera `view` of this scene's scale, over the trunk.
    pub fn camera(&self, view: crate::camera::View) -> Camera {
        let [x, y, _] = self.trunk_position();
        Camera::for_robot(view, self.options.reference_height, x, y)
            .with_view_height(self.options.view_height())
    }

    /// Draws the current state from `camera` (opening the renderer on the
    /// first call). A camera of another scale than the scene's is refused.
    pub fn render(&mut self, camera: &Camera) -> Result<RgbImage> {
        let fovy = self.data.model().vis().global.fovy as f64;
        if (camera.view_height - fovy).abs() > 1e-6 * fovy.max(1.0) {
            return Err(RenderError::invalid(
                "camera view height",
                camera.view_height,
                format!(
                    "this scene draws {fovy:.4} m tall pictures (its reference height sets it)"
                ),
            ));
        }
        if self.renderer.is_none() {
            self.renderer = Some(open_renderer(&self.data, &self.options)?);
        }
        let renderer = self.renderer.as_mut().expect("opened above");
        renderer.set_camera(camera.mjv());
        renderer
            .sync_data(&mut self.data)
            .map_err(|e| renderer_error(&e))?;
        renderer.render().map_err(|e| renderer_error(&e))?;
        let rgb = renderer
            .rgb_flat()
            .ok_or_else(|| RenderError::Renderer("RGB output is off".into()))?;
        RgbImage::from_raw(self.options.width, self.options.height, rgb.to_vec()).ok_or_else(|| {
            RenderError::Renderer("the renderer returned a picture of another size".into())
        })
    }
}

/// Opens MuJoCo's offscreen renderer for `data`'s model, mapping a failure
/// to open EGL to [`RenderError::NoEgl`].
fn open_renderer(data: &MjData<Box<MjModel>>, options: &SceneOptions) -> Result<MjRenderer> {
    let mut vis_opts = MjvOption::default();
    if options.style == Style::Plain {
        // The floor is put in group 5 (see `decorate`): hide it.
        vis_opts.geomgroup[5] = 0;
    }
    MjRenderer::builder()
        .width(options.width)
        .height(options.height)
        .opts(vis_opts)
        .build(data.model())
        .map_err(|e| match e {
            RendererError::GlutinError(g) => RenderError::NoEgl {
                detail: g.to_string(),
            },
            other => renderer_error(&other),
        })
}

fn renderer_error(e: &RendererError) -> RenderError {
    let mut msg = e.to_string();
    let mut source = std::error::Error::source(e);
    while let Some(s) = source {
        msg.push_str(&format!(": {s}"));
        source = s.source();
    }
    RenderError::Renderer(msg)
}

/// The visual additions: floor material (or hiding it), sky, robot colours.
fn decorate(spec: &mut MjSpec, options: &SceneOptions) {
    let studio = options.style == Style::Studio;
    if studio {
        spec.add_texture()
            .with_name("robocraft_render_grid")
            .with_type(MjtTexture::mjTEXTURE_2D)
            .with_builtin(MjtBuiltin::mjBUILTIN_CHECKER)
            .with_mark(MjtMark::mjMARK_EDGE)
            .with_rgb1([0.86, 0.87, 0.89])
            .with_rgb2([0.80, 0.81, 0.84])
            .with_markrgb([0.55, 0.58, 0.63])
            .with_width(64)
            .with_height(64);
        let mat = spec.add_material().with_name("robocraft_render_grid");
        mat.set_texture(MjtTextureRoleBase::mjTEXROLE_RGB, "robocraft_render_grid");
        // texuniform: the texture (2 × 2 squares, edge lines) repeats every
        // 2 / texrepeat m for a plane, so squares of 0.1 m, lines every 0.2 m.
        mat.set_texuniform(true);
        *mat.texrepeat_mut() = [10.0, 10.0];
        // The robot file's own lights (and the one the simulation's floor
        // comes with) at a third of MuJoCo's default strength, so that the
        // floor is not washed out; a sun from the front left does the rest.
        // They cast no shadow: each shadow-casting light is one more pass
        // over the geometry, and on llvmpipe the sun's shadow is enough.
        for light in spec.light_iter_mut() {
            *light.diffuse_mut() = [0.25, 0.25, 0.25];
            *light.specular_mut() = [0.05, 0.05, 0.05];
            light.set_castshadow(false);
        }
        // A sun from the front left, above: shadows, even light on the floor.
        let sun = spec.world_body_mut().add_light();
        sun.set_type(MjtLightType::mjLIGHT_DIRECTIONAL);
        *sun.pos_mut() = [0.0, 0.0, 4.0];
        *sun.dir_mut() = [-0.35, -0.45, -1.0];
        *sun.diffuse_mut() = [0.45, 0.45, 0.45];
        *sun.specular_mut() = [0.1, 0.1, 0.1];
        sun.set_castshadow(true);
        spec.add_texture()
            .with_name("robocraft_render_sky")
            .with_type(MjtTexture::mjTEXTURE_SKYBOX)
            .with_builtin(MjtBuiltin::mjBUILTIN_GRADIENT)
            .with_rgb1([0.93, 0.95, 0.98])
            .with_rgb2([0.62, 0.68, 0.76])
            .with_width(64)
            .with_height(384);
    }
    let highlight: std::collections::HashSet<&str> = options
        .highlight_bodies
        .iter()
        .map(String::as_str)
        .collect();
    let world = spec.world_body_mut();
    for g in world.geom_iter_mut(false) {
        if g.type_() == MjtGeomBase::mjGEOM_PLANE {
            if g.size()[0] <= 0.0 || g.size()[1] <= 0.0 {
                // An infinite plane would fill an orthographic picture up to
                // its top: draw a floor of FLOOR_HALF_SIZE reference heights.
                let half = FLOOR_HALF_SIZE * options.reference_height;
                *g.size_mut() = [half, half, 0.05];
            }
            if studio {
                g.set_material("robocraft_render_grid");
            } else {
                g.set_group(5);
            }
        }
    }
    paint_bodies(world, &highlight, false);
}

/// Colours the robot: geoms with MuJoCo's default grey get [`ROBOT_RGBA`];
/// geoms of highlighted bodies (and their descendants' own highlights) get
/// [`HIGHLIGHT_RGBA`].
fn paint_bodies(body: &mut MjsBody, highlight: &std::collections::HashSet<&str>, is_robot: bool) {
    let lit = is_robot && highlight.contains(body.name());
    if is_robot {
        for g in body.geom_iter_mut(false) {
            paint(g, lit);
        }
    }
    for child in body.body_iter_mut() {
        paint_bodies(child, highlight, true);
    }
}

fn paint(g: &mut MjsGeom, lit: bool) {
    if lit {
        g.set_material("");
        *g.rgba_mut() = HIGHLIGHT_RGBA;
    } else if g.material().is_empty() && *g.rgba() == [0.5, 0.5, 0.5, 1.0] {
        *g.rgba_mut() = ROBOT_RGBA;
    }
}
