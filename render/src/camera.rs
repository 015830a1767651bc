//! The fixed cameras. Every picture is taken by MuJoCo's free camera in
//! **orthographic** projection, so a metre is the same number of pixels
//! everywhere in the picture and in every picture of one robot: the scale
//! is set by the *reference height* (the bundled design's standing head
//! height), not by the design shown, so an initial and an optimised design
//! drawn with the same [`Camera`] can be compared by eye and by ruler.
//!
//! | view | azimuth | elevation | what it shows |
//! |---|---|---|---|
//! | [`View::Side`] | 90° | −18° | the robot's right side, facing right (+x), the floor grid as a band below it |
//! | [`View::ThreeQuarter`] | 135° | −22° | front right, from above, the floor grid behind |
//!
//! The picture is [`VIEW_HEIGHT_FACTOR`] reference heights tall (so
//! `pixels per metre = image height / (VIEW_HEIGHT_FACTOR × reference
//! height)`, see [`Camera::pixels_per_metre`]) and looks at a point
//! [`LOOKAT_HEIGHT_FACTOR`] reference heights above the floor, above the
//! robot's trunk (videos follow the trunk over the floor, never in height
//! or scale).

use mujoco_rs::prelude::*;

/// How many reference heights the picture's height spans.
pub const VIEW_HEIGHT_FACTOR: f64 = 1.5;
/// Height of the point looked at, in reference heights.
pub const LOOKAT_HEIGHT_FACTOR: f64 = 0.5;

/// One of the documented camera directions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum View {
    /// From the robot's right side, slightly above.
    Side,
    /// From the front right, above.
    ThreeQuarter,
}

impl View {
    /// Both views, in the order pictures show them.
    pub const ALL: [View; 2] = [View::Side, View::ThreeQuarter];

    /// (azimuth, elevation) in degrees, MuJoCo's convention.
    pub fn angles(self) -> (f64, f64) {
        match self {
            View::Side => (90.0, -18.0),
            View::ThreeQuarter => (135.0, -22.0),
        }
    }

    /// The name used on the command line and in captions.
    pub fn name(self) -> &'static str {
        match self {
            View::Side => "side",
            View::ThreeQuarter => "three-quarter",
        }
    }

    /// Parses `side` or `three-quarter` (also `34`, `3/4`).
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "side" => Some(View::Side),
            "three-quarter" | "threequarter" | "34" | "3/4" => Some(View::ThreeQuarter),
            _ => None,
        }
    }
}

/// A fixed orthographic camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// The direction.
    pub view: View,
    /// The point looked at (world, m).
    pub lookat: [f64; 3],
    /// The height the picture spans (m).
    pub view_height: f64,
}

impl Camera {
    /// The camera of `view` for a robot of reference height `reference_height`
    /// (m) standing at (`x`, `y`).
    pub fn for_robot(view: View, reference_height: f64, x: f64, y: f64) -> Self {
        Self {
            view,
            lookat: [x, y, LOOKAT_HEIGHT_FACTOR * reference_height],
            view_height: VIEW_HEIGHT_FACTOR * reference_height,
        }
    }

    /// The same camera spanning `view_height` metres (a zoomed-out video).
    pub fn with_view_height(mut self, view_height: f64) -> Self {
        self.view_height = view_height;
        self
    }

    /// Pixels per metre in a picture `image_height` pixels tall, in the
    /// plane facing the camera (a vertical length `l` appears as
    /// `l · cos(elevation)`, and depth adds to heights: see [`Camera::up`]).
    pub fn pixels_per_metre(&self, image_height: u32) -> f64 {
        image_height as f64 / self.view_height
    }

    /// The world direction that is "up" in the picture: a point `p` appears
    /// `up · p × pixels_per_metre` pixels above the picture's centre line,
    /// less `up · lookat` (MuJoCo's free-camera frame).
    pub fn up(&self) -> [f64; 3] {
        let (az, el) = self.view.angles();
        let (az, el) = (az.to_radians(), el.to_radians());
        [-el.sin() * az.cos(), -el.sin() * az.sin(), el.cos()]
    }

    /// MuJoCo's camera. `fovy` of an orthographic free camera is the model's
    /// `vis.global.fovy`, which [`crate::Scene`] sets to `view_height`.
    pub(crate) fn mjv(&self) -> MjvCamera {
        let (azimuth, elevation) = self.view.angles();
        MjvCamera {
            type_: MjtCamera::mjCAMERA_FREE as i32,
            fixedcamid: -1,
            trackbodyid: -1,
            lookat: self.lookat,
            // Far enough to see the whole robot from in front of it; the
            // projection is orthographic, so distance does not change scale.
            distance: 4.0 * self.view_height,
            azimuth,
            elevation,
            orthographic: 1,
        }
    }
}
