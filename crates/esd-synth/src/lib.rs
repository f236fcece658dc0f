//! `synth`: a synthetic but realistic robot-assisted ESD recording in the profile's MCAP layout.

pub mod error;
mod field;
mod frames_out;
pub mod monitor;
pub mod render;
pub mod scene;

pub use error::{Error, Result};

use std::io::{Seek, Write};
use std::sync::atomic::AtomicBool;

use image::RgbImage;

use esd_core::pool::{PoolOptions, default_workers, run_pool};
use esd_recording::messages::{JointStateMsg, Message, TipPoseMsg};
use esd_recording::profile::{WireEncoding, topics};
use esd_recording::video::EncodeOptions;
use esd_recording::writer::{RecordingWriter, WriterOptions};
use frames_out::FramesOut;

pub use monitor::{Monitor, MonitorShape};
pub use scene::{Scene, SceneConfig, SceneState};

use esd_recording::deid::fov::FieldOfView;

/// Log time of the first frame: 2025-01-01T00:00:00Z.
pub const START_TIME_NS: u64 = 1_735_689_600_000_000_000;

/// What to synthesise.
#[derive(Debug, Clone)]
pub struct SynthOptions {
    pub frames: u32,
    pub fps: f64,
    pub seed: u64,
    pub width: u32,
    pub height: u32,
    pub encoding: WireEncoding,
    /// Seconds between annotated frames.
    pub annotate_every_s: f64,
    pub clip_duration_s: f64,
    pub jpeg_quality: u8,
    /// Threads rendering and encoding frames (the file does not depend on it).
    pub workers: usize,
    /// Write the frames as one H.264 video stream (`CompressedVideo` on `/endoscope/video`)
    /// instead of JPEG images.
    pub video: Option<EncodeOptions>,
    /// Frame the lens's image as an endoscopy monitor shows it: this field of view, text in the
    /// black bar beside it ([`monitor`]).
    pub monitor: Option<MonitorShape>,
    /// Ranges of seconds (inclusive) whose frames are from outside the body: a grey room with
    /// skin-coloured blobs instead of tissue.
    pub out_of_body_s: Vec<(f64, f64)>,
}

impl Default for SynthOptions {
    fn default() -> Self {
        SynthOptions {
            frames: 300,
            fps: 10.0,
            seed: 1,
            width: 1300,
            height: 1024,
            encoding: WireEncoding::Protobuf,
            annotate_every_s: 1.0,
            clip_duration_s: 10.0,
            jpeg_quality: 75,
            workers: default_workers(),
            video: None,
            monitor: None,
            out_of_body_s: Vec::new(),
        }
    }
}

impl SynthOptions {
    pub fn with_frames(mut self, frames: u32) -> Self {
        self.frames = frames;
        self
    }
    pub fn with_fps(mut self, fps: f64) -> Self {
        self.fps = fps;
        self
    }
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
    pub fn with_size(mut self, width: u32, height: u32) -> Self {
        self.width = width;
        self.height = height;
        self
    }
    pub fn with_encoding(mut self, encoding: WireEncoding) -> Self {
        self.encoding = encoding;
        self
    }
    pub fn with_jpeg_quality(mut self, quality: u8) -> Self {
        self.jpeg_quality = quality;
        self
    }
    pub fn with_annotate_every_s(mut self, seconds: f64) -> Self {
        self.annotate_every_s = seconds;
        self
    }
    pub fn with_workers(mut self, workers: usize) -> Self {
        self.workers = workers.max(1);
        self
    }
    /// H.264 video frames (at the recording's frame rate) instead of JPEG.
    pub fn with_video(mut self, video: Option<EncodeOptions>) -> Self {
        self.video = video;
        self
    }

    pub fn with_monitor(mut self, monitor: Option<MonitorShape>) -> Self {
        self.monitor = monitor;
        self
    }
    pub fn with_out_of_body_s(mut self, ranges: Vec<(f64, f64)>) -> Self {
        self.out_of_body_s = ranges;
        self
    }

    /// Whether the frame at `t_s` is from outside the body.
    fn out_of_body(&self, t_s: f64) -> bool {
        self.out_of_body_s
            .iter()
            .any(|(a, b)| (*a..=*b).contains(&t_s))
    }

    /// Checks the options before anything is written.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::invalid(m));
        if self.frames == 0 {
            return bad("--frames must be at least 1".into());
        }
        if !(self.fps.is_finite() && self.fps > 0.0 && self.fps <= 1000.0) {
            return bad(format!("--fps must be in (0, 1000], got {}", self.fps));
        }
        if self.width < 16 || self.height < 16 || self.width > 8192 || self.height > 8192 {
            return bad(format!(
                "--size must be between 16x16 and 8192x8192, got {}x{}",
                self.width, self.height
            ));
        }
        if !(self.annotate_every_s.is_finite() && self.annotate_every_s >= 0.0) {
            return bad(format!(
                "--annotate-every must be >= 0 seconds (0: no annotations), got {}",
                self.annotate_every_s
            ));
        }
        if !(1..=100).contains(&self.jpeg_quality) {
            return bad(format!(
                "--jpeg-quality must be 1..=100, got {}",
                self.jpeg_quality
            ));
        }
        for (a, b) in &self.out_of_body_s {
            if !(a.is_finite() && b.is_finite() && *a >= 0.0 && a <= b) {
                return bad(format!(
                    "--out-of-body {a}-{b}: a range is START-END seconds, 0 <= START <= END"
                ));
            }
        }
        if let Some(shape) = self.monitor {
            Monitor::new(shape, self.width, self.height, self.seed)?;
        }
        if !(self.clip_duration_s.is_finite() && self.clip_duration_s > 0.0) {
            return bad("clip duration must be positive".into());
        }
        if let Some(video) = &self.video {
            if self.encoding == WireEncoding::Ros1 {
                return bad(
                    "--video h264 writes foxglove CompressedVideo, which has no ROS 1 form here; \
                     use --encoding protobuf, json or ros2"
                        .into(),
                );
            }
            if self.width % 2 == 1 || self.height % 2 == 1 {
                return bad(format!(
                    "--video h264 needs an even --size (4:2:0), got {}x{}",
                    self.width, self.height
                ));
            }
            if !(video.keyframe_every_s.is_finite() && video.keyframe_every_s > 0.0) {
                return bad(format!(
                    "--keyframe-every must be a positive number of seconds, got {}",
                    video.keyframe_every_s
                ));
            }
        }
        Ok(())
    }

    fn duration_s(&self) -> f64 {
        f64::from(self.frames) / self.fps
    }
}

/// Counts of what a synthesis wrote.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct SynthSummary {
    pub frames: u32,
    pub annotations: u32,
    pub kinematics_samples: u32,
    pub camera_infos: u32,
    pub clips: usize,
    /// `--monitor`: the field of view drawn (every pixel outside it is black or text).
    pub field_of_view: Option<FieldOfView>,
    /// `--out-of-body`: frames of the room.
    pub out_of_body_frames: u32,
}

fn ns_at(t_s: f64) -> u64 {
    START_TIME_NS + (t_s * 1e9).round() as u64
}

/// Joint names of one arm.
pub fn joint_names(arm: &str) -> Vec<String> {
    ["yaw", "pitch", "insertion", "roll", "gripper"]
        .iter()
        .map(|j| format!("{arm}_{j}"))
        .collect()
}

/// A quaternion (x, y, z, w) turning the camera's +z onto `axis`.
fn quaternion_from_z(axis: [f64; 3]) -> [f64; 4] {
    let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    if n < 1e-12 {
        return [0.0, 0.0, 0.0, 1.0];
    }
    let a = [axis[0] / n, axis[1] / n, axis[2] / n];
    let q = [-a[1], a[0], 0.0, 1.0 + a[2]];
    let qn = (q[0] * q[0] + q[1] * q[1] + q[3] * q[3]).sqrt();
    if qn < 1e-9 {
        return [1.0, 0.0, 0.0, 0.0];
    }
    [q[0] / qn, q[1] / qn, 0.0, q[3] / qn]
}

/// The kinematics of one arm at one instant: tip pose in the camera frame and joint values.
fn arm_kinematics(
    scene: &Scene,
    state: &SceneState,
    arm: &str,
    stamp_ns: u64,
) -> (TipPoseMsg, [f64; 5]) {
    let inst = if arm == "left" {
        &state.grasper
    } else {
        &state.knife
    };
    let tip = scene.camera.back_project(inst.tip_px, inst.tip_depth_m);
    let entry = scene.camera.back_project(inst.entry_px, 0.004);
    let axis = [tip[0] - entry[0], tip[1] - entry[1], tip[2] - entry[2]];
    // The arm's base sits beside the lens; the joints follow from the tip position.
    let base = if arm == "left" {
        [-0.006, -0.004, 0.0]
    } else {
        [0.006, 0.006, 0.0]
    };
    let rel = [tip[0] - base[0], tip[1] - base[1], tip[2] - base[2]];
    let yaw = rel[0].atan2(rel[2]);
    let pitch = (-rel[1]).atan2((rel[0] * rel[0] + rel[2] * rel[2]).sqrt());
    let insertion = (rel[0] * rel[0] + rel[1] * rel[1] + rel[2] * rel[2]).sqrt();
    let roll = 0.3 * (0.5 * state.t_s + if arm == "left" { 1.0 } else { 0.0 }).sin();
    let pose = TipPoseMsg {
        stamp_ns,
        frame_id: scene.camera.frame_id.clone(),
        position_m: tip,
        orientation_xyzw: quaternion_from_z(axis),
    };
    (pose, [yaw, pitch, insertion, roll, inst.opening_rad])
}

/// A frame as JPEG, with the `jpeg-encoder` crate (about 3x faster here than `image`'s encoder).
fn encode_jpeg(image: &RgbImage, quality: u8) -> Result<Vec<u8>> {
    let mut bytes = Vec::with_capacity(image.as_raw().len() / 8);
    let err = |message: String| {
        Error::Core(esd_core::Error::Encode {
            what: "a synth frame as JPEG".into(),
            message,
        })
    };
    let (w, h) = (image.width(), image.height());
    let side = |n: u32| u16::try_from(n).map_err(|_| err(format!("{w}x{h} is too large")));
    jpeg_encoder::Encoder::new(&mut bytes, quality)
        .encode(
            image.as_raw(),
            side(w)?,
            side(h)?,
            jpeg_encoder::ColorType::Rgb,
        )
        .map_err(|e| err(e.to_string()))?;
    Ok(bytes)
}

/// Writes a whole synthetic recording to `sink`; `progress` is called after each frame.
pub fn synthesize<W: Write + Seek>(
    options: &SynthOptions,
    sink: W,
    mut progress: impl FnMut(u32),
) -> Result<(W, SynthSummary)> {
    options.validate()?;
    let scene = Scene::new(SceneConfig {
        width: options.width,
        height: options.height,
        seed: options.seed,
        clip_duration_s: options.clip_duration_s,
        duration_s: options.duration_s(),
    });
    let mut writer = RecordingWriter::new(sink, &WriterOptions::new(options.encoding))?;
    let monitor = options
        .monitor
        .map(|shape| Monitor::new(shape, options.width, options.height, options.seed))
        .transpose()?;
    let mut summary = SynthSummary {
        clips: scene.clips.len(),
        field_of_view: monitor.as_ref().map(|m| m.fov),
        ..SynthSummary::default()
    };
    let frame_period_s = 1.0 / options.fps;
    // Kinematics at a multiple of the frame rate (about 50 Hz), so every frame has a sample at its time.
    let kin_per_frame = (50.0 / options.fps).ceil().max(1.0) as u32;
    let annotate_every_frames = if options.annotate_every_s > 0.0 {
        Some(((options.annotate_every_s * options.fps).round() as u32).max(1))
    } else {
        None
    };
    let camera_every_frames = (options.fps.round() as u32).max(1);
    let video = options.video.map(|v| v.with_fps(options.fps as f32));
    let mut frames_out = FramesOut::new(video, options.jpeg_quality)?;
    let mut previous_joints: Option<(f64, [[f64; 5]; 2])> = None;
    // Frames are rendered (and JPEG-encoded) in parallel, each by one worker, and written in
    // order, with the kinematics, camera models and annotations around them, by this thread
    // (which encodes H.264, a stream of frames in order).
    let never_stop = AtomicBool::new(false);
    run_pool(
        0..options.frames,
        PoolOptions::new(options.workers),
        |_| Ok(RgbImage::new(options.width, options.height)),
        |image, _, frame| {
            let t_s = f64::from(frame) * frame_period_s;
            if options.out_of_body(t_s) {
                monitor::room(image, options.seed, t_s);
            } else {
                render::render(&scene, &scene.state_at(t_s), image);
            }
            if let Some(monitor) = &monitor {
                monitor.frame(image);
            }
            let rendered =
                FramesOut::worker_side(options.video.is_some(), image, options.jpeg_quality);
            (frame, rendered)
        },
        |_, (frame, rendered)| {
            let t_frame = f64::from(frame) * frame_period_s;
            if frame % camera_every_frames == 0 {
                let stamp = ns_at(t_frame);
                let mut camera = scene.camera.clone();
                camera.stamp_ns = stamp;
                writer.write(topics::CAMERA_INFO, stamp, &Message::CameraModel(camera))?;
                summary.camera_infos += 1;
            }
            for k in 0..kin_per_frame {
                let t = t_frame + f64::from(k) * frame_period_s / f64::from(kin_per_frame);
                let stamp = ns_at(t);
                let state = scene.state_at(t);
                let mut joints = [[0.0; 5]; 2];
                for (i, (arm, joint_topic, tip_topic)) in [
                    ("left", topics::JOINTS_LEFT, topics::TIP_LEFT),
                    ("right", topics::JOINTS_RIGHT, topics::TIP_RIGHT),
                ]
                .into_iter()
                .enumerate()
                {
                    let (pose, position) = arm_kinematics(&scene, &state, arm, stamp);
                    joints[i] = position;
                    let velocity: Vec<f64> = match previous_joints {
                        Some((t0, prev)) if t > t0 => position
                            .iter()
                            .zip(prev[i])
                            .map(|(p, p0)| (p - p0) / (t - t0))
                            .collect(),
                        _ => vec![0.0; 5],
                    };
                    // Effort: a simple spring model of tissue resistance along the insertion axis.
                    let effort = vec![0.0, 0.0, 40.0 * (position[2] - 0.03).max(0.0), 0.0, 0.0];
                    let msg = JointStateMsg {
                        stamp_ns: stamp,
                        frame_id: format!("{arm}_arm_base"),
                        name: joint_names(arm),
                        position: position.to_vec(),
                        velocity,
                        effort,
                    };
                    writer.write(joint_topic, stamp, &Message::JointState(msg))?;
                    writer.write(tip_topic, stamp, &Message::TipPose(pose))?;
                }
                previous_joints = Some((t, joints));
                summary.kinematics_samples += 1;
            }

            let stamp = ns_at(t_frame);
            let (topic, img) = frames_out.message(rendered?, stamp, &scene.camera.frame_id)?;
            writer.write(topic, stamp, &Message::Image(img))?;
            summary.frames += 1;
            summary.out_of_body_frames += u32::from(options.out_of_body(t_frame));
            if annotate_every_frames.is_some_and(|n| frame % n == 0) {
                let state = scene.state_at(t_frame);
                let annotation = scene.annotation(&state, stamp);
                writer.write(topics::ANNOTATION, stamp, &Message::Annotation(annotation))?;
                summary.annotations += 1;
            }
            progress(frame + 1);
            Ok::<(), Error>(())
        },
        &never_stop,
    )?;
    let sink = writer.finish()?;
    Ok((sink, summary))
}

/// Renders the frame at `t_s` of a scene (for tests and previews).
pub fn render_frame(scene: &Scene, t_s: f64) -> (SceneState, RgbImage) {
    let state = scene.state_at(t_s);
    let mut image = RgbImage::new(scene.config.width, scene.config.height);
    render::render(scene, &state, &mut image);
    (state, image)
}
