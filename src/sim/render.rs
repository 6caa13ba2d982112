//! Offscreen rendering: the [`Renderer`] (headless EGL) and the render copies of a [`Model`].

use super::{Model, Sim};
use mujoco_rs::mujoco_c as ffi;

/// Why offscreen rendering could not start or run.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No OpenGL context could be opened offscreen through EGL (no libEGL, no Mesa driver, no device).
    #[error(
        "no offscreen OpenGL through EGL ({0}): install libegl1 libegl-mesa0 libgl1-mesa-dri (Debian/Ubuntu)"
    )]
    NoEgl(String),
    /// The requested image is larger than the model's offscreen buffer (`<visual><global offwidth offheight>`).
    #[error(
        "a {width}×{height} image does not fit the model's {offwidth}×{offheight} offscreen buffer"
    )]
    TooLarge {
        width: usize,
        height: usize,
        offwidth: usize,
        offheight: usize,
    },
    /// MuJoCo's renderer failed on a frame.
    #[error("rendering failed: {0}")]
    Frame(String),
}

/// Slices and stacks of a rendered capsule or cylinder (MuJoCo's default is 28 and 16).
const RENDER_SLICES: i32 = 12;

/// Where a free camera looks from: MuJoCo's `mjvCamera` of type free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraView {
    /// The point looked at (world, m).
    pub lookat: [f64; 3],
    /// Distance from the point (m).
    pub distance: f64,
    /// Azimuth (degrees, about +z; 0 looks along +x).
    pub azimuth: f64,
    /// Elevation (degrees; negative looks down).
    pub elevation: f64,
}

impl Model {
    /// A copy of the model for rendering on a software rasteriser, where every triangle and every pass costs CPU
    /// time: no shadow maps and no multisampling (most of a frame's time on Mesa's llvmpipe), finite planes
    /// drawn as one grid cell instead of one per `size[2]` (the floor's 100 × 100 cells were a fifth of a
    /// frame; under directional lights and no texture a plane is evenly lit either way), box faces as one quad
    /// instead of 4 × 4 (flat faces under directional lights look the same), and capsules and cylinders with 12
    /// slices and stacks instead of 28 and 16 (still round at 640 × 480). The physics model is untouched: these
    /// are rendering-only fields.
    pub fn render_copy(&self) -> Model {
        let mut copy = self.duplicate();
        // SAFETY: exclusive access to the copy; `light_castshadow` has `nlight` entries and `geom_type` and
        // `geom_size` have `ngeom` and 3 × `ngeom` for the model's lifetime; `vis.quality` holds plain fields
        // read when a rendering context is made or a scene is drawn.
        unsafe {
            let m = copy.raw.ffi_mut();
            m.vis.quality.offsamples = 0;
            m.vis.quality.numquads = 1;
            m.vis.quality.numslices = RENDER_SLICES;
            m.vis.quality.numstacks = RENDER_SLICES;
            if m.nlight > 0 {
                std::slice::from_raw_parts_mut(m.light_castshadow, m.nlight as usize).fill(false);
            }
            let ngeom = m.ngeom.max(0) as usize;
            if ngeom > 0 {
                let types = std::slice::from_raw_parts(m.geom_type, ngeom);
                let sizes = std::slice::from_raw_parts_mut(m.geom_size, 3 * ngeom);
                for (g, &t) in types.iter().enumerate() {
                    let s = &mut sizes[3 * g..3 * g + 3];
                    // An infinite plane (size 0) keeps MuJoCo's own grid.
                    if t == ffi::mjtGeom::mjGEOM_PLANE as i32 && s[0] > 0.0 && s[1] > 0.0 {
                        s[2] = s[0].max(s[1]);
                    }
                }
            }
        }
        copy
    }

    /// The render copy split in two layers: every geom but the planes, and the planes alone. Each hides the
    /// other's geoms by alpha 0, which MuJoCo's scene skips, and both hide the sites. Under directional lights and no shadows, a
    /// plane's pixels do not depend on what else is in view, so the planes rendered once are a backdrop for
    /// every frame of a fixed camera, and each frame rasterises only the hand and the object (the floor was a
    /// quarter of a frame's time on llvmpipe).
    pub fn render_layers(&self) -> (Model, Model) {
        let mut front = self.render_copy();
        let mut back = self.render_copy();
        for (model, keep_planes) in [(&mut front, false), (&mut back, true)] {
            // SAFETY: exclusive access to the copy; `geom_type`, `geom_rgba` and `site_rgba` have `ngeom`,
            // 4 × `ngeom` and 4 × `nsite` entries for the model's lifetime; colours are read when a scene is
            // updated.
            unsafe {
                let m = model.raw.ffi_mut();
                let ngeom = m.ngeom.max(0) as usize;
                if ngeom == 0 {
                    continue;
                }
                let types = std::slice::from_raw_parts(m.geom_type, ngeom);
                let rgba = std::slice::from_raw_parts_mut(m.geom_rgba, 4 * ngeom);
                for (g, &t) in types.iter().enumerate() {
                    if (t == ffi::mjtGeom::mjGEOM_PLANE as i32) != keep_planes {
                        rgba[4 * g + 3] = 0.0;
                    }
                }
                // Sites are markers inside geoms; without the floor in the front layer, those under the floor
                // would show through it.
                if m.nsite > 0 {
                    std::slice::from_raw_parts_mut(m.site_rgba, 4 * m.nsite as usize)
                        .chunks_exact_mut(4)
                        .for_each(|c| c[3] = 0.0);
                }
            }
        }
        (front, back)
    }

    /// The offscreen buffer's size (`<visual><global offwidth offheight>`).
    pub fn offscreen_size(&self) -> (usize, usize) {
        let g = &self.ffi().vis.global;
        (g.offwidth.max(0) as usize, g.offheight.max(0) as usize)
    }
}

/// An offscreen renderer (mujoco-rs's `MjRenderer` on a headless EGL context) for one model.
pub struct Renderer {
    raw: mujoco_rs::renderer::MjRenderer,
    width: usize,
    height: usize,
}

impl Renderer {
    /// Opens an offscreen context of `width × height` pixels for `model`. Checks the size against the model's
    /// offscreen buffer first (MuJoCo stops the process on a viewport larger than its buffer), and opens the EGL
    /// context before MuJoCo loads OpenGL, so a machine without EGL gets an error, not an exit.
    pub fn new(model: &Model, width: usize, height: usize) -> Result<Renderer, RenderError> {
        let (offwidth, offheight) = model.offscreen_size();
        if width == 0 || height == 0 || width > offwidth || height > offheight {
            return Err(RenderError::TooLarge {
                width,
                height,
                offwidth,
                offheight,
            });
        }
        let raw = mujoco_rs::renderer::MjRenderer::builder()
            .width(width as u32)
            .height(height as u32)
            .rgb(true)
            .depth(false)
            .build(&model.raw)
            .map_err(|e| match e {
                mujoco_rs::renderer::RendererError::GlutinError(g) => {
                    RenderError::NoEgl(g.to_string())
                }
                other => RenderError::Frame(other.to_string()),
            })?;
        Ok(Renderer { raw, width, height })
    }

    /// Image size in pixels.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Draws the geoms of `groups` (0–5) as well as MuJoCo's default 0–2.
    pub fn show_geom_groups(&mut self, groups: &[usize]) {
        let shown = &mut self.raw.opts_mut().geomgroup;
        for &g in groups {
            if let Some(flag) = shown.get_mut(g) {
                *flag = 1;
            }
        }
    }

    /// Points the free camera.
    pub fn set_view(&mut self, view: CameraView) {
        let cam = self.raw.camera_mut();
        cam.type_ = ffi::mjtCamera::mjCAMERA_FREE as i32;
        cam.lookat = view.lookat;
        cam.distance = view.distance;
        cam.azimuth = view.azimuth;
        cam.elevation = view.elevation;
    }

    /// Renders the simulation's current state (call [`Sim::forward`] after restoring a state) and returns the
    /// image as RGB bytes, row-major from the top, `width × height × 3` long.
    pub fn render(&mut self, sim: &mut Sim) -> Result<&[u8], RenderError> {
        self.raw
            .sync_data(&mut sim.data)
            .map_err(|e| RenderError::Frame(e.to_string()))?;
        self.raw
            .render()
            .map_err(|e| RenderError::Frame(e.to_string()))?;
        self.raw
            .rgb_flat()
            .ok_or_else(|| RenderError::Frame("no RGB buffer".into()))
    }
}
