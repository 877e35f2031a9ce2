//! The trial protocol: does the hand, placed at a grasp, pick the object up
//! and keep it through lift and shake?
//!
//! The object stands on the table (its frame's z up, lowest point on the
//! table top, see [`crate::object`]) and settles for [`TrialConfig::settle_s`].
//! The grasp pose (object frame, GPG hand frame) gives the hand's pose:
//!
//! 1. **Approach** (after the paper's GraspIt! protocol): the hand starts
//!    [`TrialConfig::approach_distance_m`] (20 cm) back along its approach
//!    axis, fully open, and moves along it at [`TrialConfig::approach_speed_m_s`]
//!    until any gripper collider touches the object or the table, or it
//!    reaches the grasp pose. Its free flight, the stretch over which no
//!    gripper collider can come within [`TrialConfig::approach_clearance_m`]
//!    (1 cm) of the object or the table (cast along the approach), is
//!    jumped in one move with the fingers given the hand's velocity, not
//!    stepped: nothing can touch there, and it is up to a fifth of a trial.
//! 2. **Close**: the closing command ramps 0 → 1 over [`TrialConfig::close_s`],
//!    then holds for [`TrialConfig::close_hold_s`]; motors are force-limited
//!    ([`crate::coupling`]). No finger touching the object ends the trial
//!    ([`TrialOutcome::NoContact`]).
//! 3. **Lift** [`TrialConfig::lift_m`] (10 cm) straight up (world +z) over
//!    [`TrialConfig::lift_s`], on a smooth (1 − cos) profile.
//! 4. **Shake**: [`TrialConfig::shake_count`] sinusoidal cycles of
//!    [`TrialConfig::shake_amplitude_m`] at [`TrialConfig::shake_frequency_hz`],
//!    each along a random direction drawn from [`TrialConfig::seed`] (defaults:
//!    5 mm at 5 Hz, peak acceleration 4.9 m/s²).
//! 5. **Hold** still for [`TrialConfig::hold_s`].
//!
//! *Slip* is how far the object's centre of mass moved in the hand's frame
//! since the end of closing, measured every step and reported
//! ([`TrialReport::slip_m`], [`TrialReport::max_slip_m`]). What passes is
//! [`TrialConfig::pass_rule`] ([`crate::pass_rule`]):
//!
//! - [`PassRule::Lifted`] (default), a lift that holds, as real-robot
//!   protocols count it: at the end of the hold the object's lowest point
//!   is at least [`TrialConfig::min_lift_height_m`] (5 cm) above the table
//!   and at least min(2, fingers) fingers touch it; otherwise
//!   [`TrialOutcome::Dropped`]. A trial is cut short as `Dropped` once, after
//!   the lift started, no finger has touched the object for
//!   [`crate::pass_rule::DROP_NO_CONTACT_S`]. With no lift phase
//!   (`lift_m == 0`) only the fingers count.
//! - [`PassRule::Slip`], the earlier rule: from the start of the lift on, a
//!   slip above [`TrialConfig::slip_threshold_m`] (2 cm) fails the trial at
//!   once ([`TrialOutcome::Slipped`]); a trial passes when it reaches the end
//!   of the hold within it.
//!
//! The gripper's root body is kinematic: it follows this trajectory exactly
//! whatever the object does. Time step 1/240 s (at 1/60 s held objects
//! drop). Same inputs and seed ⇒ the same report, bit for bit.

use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use grasp_proposal::Grasp;

use crate::coupling::{Coupling, ProximalStop, joint_targets, stopping_contacts};
use crate::error::{Result, SimError};
use crate::gripper::GripperModel;
use crate::object::SimObject;
use crate::pass_rule::{DROP_NO_CONTACT_S, FrictionModel, PassRule, lifted_verdict};
use crate::record::McapRecorder;
use crate::scene::{Scene, fingers_touching};
use crate::trial_record::{StepRecorder, TrialRecording};

const CONTACT_HZ: f32 = 120.0;

/// Parameters of a trial; [`Default`] gives the documented protocol.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TrialConfig {
    /// Integration step, seconds (≤ 1/240).
    pub dt_s: f32,
    /// Rapier solver iterations (substeps) per step, each running
    /// [`Self::pgs_iterations`] Gauss–Seidel sweeps. Measured against a
    /// 32 × 1 run on 360 sampled trials (box, mug, bottle, can; all three
    /// grippers, seed 3), with friction in the bias pass: 4 × 3 agrees on
    /// 333 pass/fail verdicts (331 with 2 substeps in free motion, the
    /// default), 8 × 1 on 336, 16 × 1 on 343, 4 × 2 on 324, 4 × 1 on 305;
    /// a parallel-jaw trial took 15 ms at 4 × 3 against 19 ms at 8 × 1
    /// (docs/PERFORMANCE.md, session 6). The joints are re-linearised once a substep, and that
    /// (not the contact sweeps) is most of rapier's cost here.
    pub solver_iterations: usize,
    /// Gauss–Seidel sweeps within each substep (rapier's
    /// `num_internal_pgs_iterations`).
    pub pgs_iterations: usize,
    /// Solve friction in rapier's biased (penetration-correcting) pass too,
    /// not only in the relax pass. Rapier leaves it off for tall stacks; a
    /// grasp is the opposite case, an object held only by friction against
    /// fingers that press into it. Without it the verdicts never settle
    /// (169 and 204 of the 360 trials above pass at 16 and 32 substeps)
    /// because the held object slides while the fingers' penetration is
    /// corrected.
    pub friction_in_bias_pass: bool,
    /// Substeps of a step that starts with no gripper collider near (within
    /// rapier's prediction distance of) the object or the table: the
    /// approach, the fingers closing through air, where only the joint
    /// motors are solved.
    pub free_motion_iterations: usize,
    /// Stiffness of rapier's soft contacts between moving bodies (its
    /// default is 30 Hz, under which a light finger pressing with tens of
    /// newtons sinks centimetres into the object).
    pub contact_natural_frequency_hz: f32,
    /// Object settling on the table before the approach, seconds.
    pub settle_s: f32,
    /// Start distance behind the grasp pose along the approach, metres.
    pub approach_distance_m: f32,
    /// Approach speed, metres per second.
    pub approach_speed_m_s: f32,
    /// The approach's free flight (the travel over which no gripper
    /// collider can come within this many metres of the object or the
    /// table, found by shape casting) is jumped in one go, at the approach
    /// speed, instead of stepped; the rest is stepped. `None` steps all of it.
    pub approach_clearance_m: Option<f32>,
    /// Ramp of the closing command from open to closed, seconds.
    pub close_s: f32,
    /// Time closed before lifting, seconds.
    pub close_hold_s: f32,
    /// Lift height, straight up (world +z), metres; 0 skips lift and shake.
    pub lift_m: f32,
    /// Duration of the lift, seconds.
    pub lift_s: f32,
    /// Number of shake cycles; 0 skips the shake.
    pub shake_count: u32,
    /// Amplitude of each shake cycle, metres.
    pub shake_amplitude_m: f32,
    /// Frequency of the shake, hertz.
    pub shake_frequency_hz: f32,
    /// Time held still after the shake, seconds.
    pub hold_s: f32,
    /// Largest allowed slip of the object in the hand under
    /// [`PassRule::Slip`], metres.
    pub slip_threshold_m: f32,
    /// What counts as a pass ([`crate::pass_rule`]); default
    /// [`PassRule::Lifted`].
    pub pass_rule: PassRule,
    /// Under [`PassRule::Lifted`], how high the object's lowest point must
    /// be above the table top at the end of the hold, metres (default
    /// 0.05, half the default lift: an object that slid down the pads but
    /// is still carried counts, one resting on the table does not).
    /// Ignored when `lift_m == 0`.
    pub min_lift_height_m: f32,
    /// Contact friction model (rapier's). Default
    /// [`FrictionModel::Simplified`], chosen on measurement: slip in mm at
    /// the start of the hold → after 0.2 s → 2 s → 4 s of hold (default
    /// trial otherwise; 5 × 5 × 10 cm box of 0.2 kg, a 6.6 × 10 cm
    /// 32-sided cylinder hull of 0.35 kg, centred side grasps):
    ///
    /// | case | Simplified | Coulomb |
    /// |---|---|---|
    /// | box, parallel jaw | 0.6 → 0.7 → 0.6 → 0.9 | 7.2 → 8.8 → 20.5 → 35.2 |
    /// | box, parallel jaw, 10-ball pads | 0.1 → 0.1 → 0.2 → 0.2 | 0.3 → 0.2 → 0.2 → 0.2 |
    /// | box, 3-finger | 3.1 → 3.2 → 3.9 → 5.5 | 0.3 → 0.3 → 0.3 → 0.4 |
    /// | cylinder, parallel jaw | 0.6 → 0.5 → 1.6 → 2.5 | 1.4 → 1.6 → 3.7 → 3.3 |
    /// | cylinder, parallel jaw, pads | 1.3 → 1.4 → 2.1 → 3.1 | 1.0 → 1.3 → 3.1 → 3.3 |
    /// | cylinder, 3-finger | 0.9 → 0.9 → 1.4 → 2.1 | 0.5 → 0.6 → 0.9 → 1.2 |
    /// | 0.5 kg box, parallel jaw | 1.5 → 1.4 → 2.4 → 5.0 | 1.6 → 1.7 → 4.1 → 11.6 |
    /// | 0.5 kg box, parallel jaw, pads | 1.0 → 1.4 → 1.9 → 1.8 | 0.8 → 1.0 → 2.5 → 3.1 |
    /// | 1 kg box, parallel jaw | 7.4 → 8.8 → 35.7 → 42.6 | 5.1 → 6.7 → 18.6 → 27.5 |
    /// | 1 kg box, parallel jaw, pads | 2.2 → 2.8 → 7.5 → 12.1 | 2.1 → 2.6 → 9.1 → 15.7 |
    /// | 0.5 kg box, 3-finger | 0.9 → 0.9 → 1.1 → 2.5 | 0.1 → 0.1 → 0.1 → 0.1 |
    /// | 1 kg box, 3-finger | 0.9 → 0.9 → 1.1 → 1.4 | 0.7 → 0.8 → 0.8 → 0.8 |
    ///
    /// (Rows without a mass are the 0.2 kg box.) Neither model wins
    /// everywhere: Coulomb (one friction row per contact point, no twist
    /// row) holds the 3-finger hand's three pads still but lets the
    /// parallel jaw's 0.2 kg box creep 35 mm in 4 s where Simplified (one
    /// row per four points plus a twist row) creeps 0.9 mm, and the parallel
    /// jaw is the hand most trials use. Pads of several contact points
    /// (ten 1.5 mm balls proud of each jaw's face, tried in a scratch test,
    /// not shipped) cut creep under either model but cost ~45 % more time a
    /// trial, and a 1 kg box still creeps 12 mm in 4 s with them though
    /// 96 N of friction holds its 9.8 N: what remains is soft-contact
    /// drift, not the friction model. On 12 hand-made grasps each of three
    /// YCB meshes (hull, V-HACD 32 and 64 colliders: 108 trials) the two
    /// models agreed on every Lifted verdict but one; every trial in the
    /// table held under [`PassRule::Lifted`].
    pub friction_model: FrictionModel,
    /// Which contacts stop a proximal finger joint ([`crate::coupling`]);
    /// default [`ProximalStop::Fingertip`].
    pub proximal_stop: ProximalStop,
    /// Friction coefficients; rapier uses the mean of the two surfaces'.
    pub object_friction: f32,
    /// Friction coefficient of the finger surfaces.
    pub finger_friction: f32,
    /// Friction coefficient of the table top.
    pub table_friction: f32,
    /// Multiplies every joint's URDF effort limit (its motor's force cap).
    pub effort_scale: f32,
    /// Position-motor gains of prismatic joints: N/m and N·s/m.
    pub prismatic_stiffness_n_m: f32,
    /// Damping of the prismatic position motors, N·s/m.
    pub prismatic_damping_n_s_m: f32,
    /// Position-motor gains of revolute joints: N·m/rad and N·m·s/rad.
    pub revolute_stiffness_nm_rad: f32,
    /// Damping of the revolute position motors, N·m·s/rad.
    pub revolute_damping_nm_s_rad: f32,
    /// Holds the object still where it stands, as GraspIt! closes a hand on
    /// a static body: fingers stop where they meet its surface instead of
    /// pushing it away. For closing-only trials (no lift); a fixed object
    /// cannot be lifted.
    pub fix_object: bool,
    /// Draws the shake directions.
    pub seed: u64,
}

impl Default for TrialConfig {
    fn default() -> Self {
        TrialConfig {
            dt_s: 1.0 / 240.0,
            solver_iterations: 4,
            pgs_iterations: 3,
            friction_in_bias_pass: true,
            free_motion_iterations: 2,
            contact_natural_frequency_hz: CONTACT_HZ,
            settle_s: 0.02,
            approach_distance_m: 0.20,
            approach_speed_m_s: 0.5,
            approach_clearance_m: Some(0.01),
            close_s: 0.3,
            close_hold_s: 0.1,
            lift_m: 0.10,
            lift_s: 0.3,
            shake_count: 3,
            shake_amplitude_m: 0.005,
            shake_frequency_hz: 5.0,
            hold_s: 0.2,
            slip_threshold_m: 0.02,
            pass_rule: PassRule::Lifted,
            min_lift_height_m: 0.05,
            friction_model: FrictionModel::Simplified,
            proximal_stop: ProximalStop::Fingertip,
            object_friction: 0.6,
            finger_friction: 1.0,
            table_friction: 0.5,
            effort_scale: 1.0,
            prismatic_stiffness_n_m: 5000.0,
            prismatic_damping_n_s_m: 50.0,
            revolute_stiffness_nm_rad: 20.0,
            revolute_damping_nm_s_rad: 0.2,
            fix_object: false,
            seed: 0,
        }
    }
}

impl TrialConfig {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<()> {
        if !(self.dt_s.is_finite() && self.dt_s > 0.0 && self.dt_s <= 1.0 / 240.0 + 1e-9) {
            return Err(SimError::invalid(
                "dt_s",
                format!(
                    "{} s: must be in (0, 1/240] (held objects drop at 1/60)",
                    self.dt_s
                ),
            ));
        }
        if self.solver_iterations == 0 {
            return Err(SimError::invalid("solver_iterations", "must be at least 1"));
        }
        if self.pgs_iterations == 0 {
            return Err(SimError::invalid("pgs_iterations", "must be at least 1"));
        }
        if self.free_motion_iterations == 0 {
            return Err(SimError::invalid(
                "free_motion_iterations",
                "must be at least 1",
            ));
        }
        let positive = [
            ("approach_speed_m_s", self.approach_speed_m_s),
            ("close_s", self.close_s),
            (
                "contact_natural_frequency_hz",
                self.contact_natural_frequency_hz,
            ),
            ("slip_threshold_m", self.slip_threshold_m),
            ("effort_scale", self.effort_scale),
            ("prismatic_stiffness_n_m", self.prismatic_stiffness_n_m),
            ("revolute_stiffness_nm_rad", self.revolute_stiffness_nm_rad),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(SimError::invalid(field, format!("{v} must be > 0")));
            }
        }
        let non_negative = [
            ("settle_s", self.settle_s),
            ("approach_distance_m", self.approach_distance_m),
            ("close_hold_s", self.close_hold_s),
            ("lift_m", self.lift_m),
            ("lift_s", self.lift_s),
            ("shake_amplitude_m", self.shake_amplitude_m),
            ("shake_frequency_hz", self.shake_frequency_hz),
            ("hold_s", self.hold_s),
            ("min_lift_height_m", self.min_lift_height_m),
            ("object_friction", self.object_friction),
            ("finger_friction", self.finger_friction),
            ("table_friction", self.table_friction),
            ("prismatic_damping_n_s_m", self.prismatic_damping_n_s_m),
            ("revolute_damping_nm_s_rad", self.revolute_damping_nm_s_rad),
        ];
        for (field, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SimError::invalid(field, format!("{v} must be ≥ 0")));
            }
        }
        if let Some(c) = self.approach_clearance_m
            && !(c.is_finite() && c > 0.0)
        {
            return Err(SimError::invalid(
                "approach_clearance_m",
                format!("{c} must be a distance > 0 m"),
            ));
        }
        if self.fix_object && (self.lift_m > 0.0 || self.shake_count > 0) {
            return Err(SimError::invalid(
                "fix_object",
                "a fixed object cannot be lifted or shaken: set lift_m = 0 and shake_count = 0",
            ));
        }
        if self.shake_count > 0 && self.shake_frequency_hz <= 0.0 {
            return Err(SimError::invalid(
                "shake_frequency_hz",
                "must be > 0 when shaking",
            ));
        }
        Ok(())
    }

    /// Simulated time after `steps` steps, nanoseconds.
    pub fn sim_time_ns(&self, steps: u32) -> u64 {
        (steps as f64 * self.dt_s as f64 * 1e9).round() as u64
    }

    fn steps(&self, seconds: f32) -> u32 {
        (seconds / self.dt_s).round() as u32
    }
}

/// The phases of a trial, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TrialPhase {
    /// Object settling on the table.
    Settle,
    /// Hand moving in along the approach.
    Approach,
    /// Fingers closing.
    Close,
    /// Lifting the object.
    Lift,
    /// Shaking it.
    Shake,
    /// Holding it still.
    Hold,
    /// Every phase completed.
    Done,
}

/// How a trial ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TrialOutcome {
    /// Passed: held through the hold phase by [`TrialConfig::pass_rule`].
    Held,
    /// No finger touched the object after closing.
    NoContact,
    /// The object slipped more than the threshold ([`PassRule::Slip`] only).
    Slipped,
    /// [`PassRule::Lifted`] only: the object left the fingers after the lift
    /// started, or ended the hold too low or with too few fingers on it.
    Dropped,
    /// The simulation produced non-finite poses.
    Unstable,
}

/// Touching contact points between one finger and the object.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct FingerContacts {
    /// Finger name (its first link).
    pub finger: String,
    /// Number of touching contact points.
    pub points: u32,
}

/// A joint's value at the end of the trial (radians or metres).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct JointValue {
    /// Joint name.
    pub joint: String,
    /// Its value, radians (revolute) or metres (prismatic).
    pub value: f32,
}

/// What happened in one trial. Lengths in metres.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TrialReport {
    /// Whether the trial passed under [`TrialConfig::pass_rule`].
    pub passed: bool,
    /// How the trial ended.
    pub outcome: TrialOutcome,
    /// The phase in which the trial ended ([`TrialPhase::Done`] if it ran to the end).
    pub phase_reached: TrialPhase,
    /// Slip at the end of the trial (or when it was cut short).
    pub slip_m: f32,
    /// Largest slip seen from the end of closing on.
    pub max_slip_m: f32,
    /// How far the hand travelled of the approach distance.
    pub approach_travel_m: f32,
    /// How much of `approach_travel_m` was free flight jumped rather than
    /// stepped ([`TrialConfig::approach_clearance_m`]).
    pub approach_jumped_m: f32,
    /// Whether a contact stopped the approach before the grasp pose.
    pub approach_blocked: bool,
    /// Touching contact points per finger at the end of closing.
    pub contacts: Vec<FingerContacts>,
    /// Sum of `contacts`.
    pub contact_count: u32,
    /// How many fingers touched the object at the end of closing.
    pub fingers_in_contact: u32,
    /// Height the object's centre of mass gained from the end of closing.
    pub object_lift_m: f32,
    /// Height of the object's lowest point above the table top at the end
    /// of the trial.
    pub object_height_m: f32,
    /// How many fingers touched the object at the end of the trial (the
    /// test of `fingers_in_contact`).
    pub fingers_in_contact_end: u32,
    /// Every movable joint's value at the end of the trial.
    pub final_joint_values: Vec<JointValue>,
    /// Time steps of simulated time, jumped ones included.
    pub steps: u32,
}

/// Where the object stands in the world: its frame's orientation, lowest
/// point on the table top (z = 0).
pub fn world_from_object(object: &SimObject) -> Isometry3<f32> {
    Isometry3::translation(0.0, 0.0, -object.aabb_min.z)
}

struct Run<'a> {
    scene: Scene,
    /// Present only in recorded trials; it reads poses and never writes them.
    recording: Option<StepRecorder<'a>>,
    gripper: &'a GripperModel,
    solver_iterations: usize,
    free_motion_iterations: usize,
    coupling: Coupling,
    proximal_stop: ProximalStop,
    command: f32,
    steps: u32,
    /// Object centre of mass in the root frame at the end of closing.
    reference: Option<Point3<f32>>,
    slip: f32,
    max_slip: f32,
    /// Fingers touching the object as the last step began.
    fingers_touching: u32,
    /// Consecutive measured steps with no finger touching the object.
    untouched_steps: u32,
}

impl Run<'_> {
    fn step(&mut self, root: &Isometry3<f32>) {
        self.scene.move_root(root);
        let current = self.scene.joint_values(self.gripper);
        let per_body = self
            .scene
            .object_contacts_per_body(self.gripper.bodies.len());
        let touches = stopping_contacts(self.gripper, &per_body, self.proximal_stop);
        self.fingers_touching = fingers_touching(self.gripper, &per_body);
        let targets = self
            .coupling
            .targets(self.gripper, self.command, &current, &touches);
        self.scene.set_joint_targets(&targets);
        let iterations = if self.scene.gripper_near_anything() {
            self.solver_iterations
        } else {
            self.free_motion_iterations
        };
        self.scene.set_solver_iterations(iterations);
        self.scene.world.step();
        self.steps += 1;
        if let Some(r) = &mut self.recording {
            r.after_step(&self.scene, self.steps);
        }
    }

    /// Updates the slip; the outcome that ends the trial when the object is
    /// lost (by `config`'s rule) or poses are non-finite.
    fn measure(&mut self, config: &TrialConfig) -> std::result::Result<(), TrialOutcome> {
        let Some(reference) = self.reference else {
            return Ok(());
        };
        let com = Point3::from(self.scene.object_com());
        let root = self.scene.body_pose(0);
        let in_hand = root.inverse() * com;
        if !in_hand.coords.iter().all(|c| c.is_finite()) {
            return Err(TrialOutcome::Unstable);
        }
        self.slip = (in_hand - reference).norm();
        self.max_slip = self.max_slip.max(self.slip);
        match config.pass_rule {
            PassRule::Slip if self.slip > config.slip_threshold_m => Err(TrialOutcome::Slipped),
            PassRule::Slip => Ok(()),
            PassRule::Lifted => {
                if self.fingers_touching > 0 {
                    self.untouched_steps = 0;
                } else {
                    self.untouched_steps += 1;
                }
                if self.untouched_steps >= config.steps(DROP_NO_CONTACT_S).max(1) {
                    Err(TrialOutcome::Dropped)
                } else {
                    Ok(())
                }
            }
        }
    }
}

/// Runs one trial of `grasp` (object frame) on `object` with `gripper`.
///
/// Errors only on invalid input (configuration out of range, non-finite
/// grasp pose); a grasp that fails is a report with `passed == false`.
pub fn simulate_grasp(
    object: &SimObject,
    grasp: &Grasp,
    gripper: &GripperModel,
    config: &TrialConfig,
) -> Result<TrialReport> {
    run_trial(object, grasp, gripper, config, None)
}

/// [`simulate_grasp`], recording the scene and the bodies' poses into
/// `recorder` as [`crate::trial_record`] describes. The report is the one
/// [`simulate_grasp`] gives: recording only reads the simulation.
pub fn simulate_grasp_recorded(
    object: &SimObject,
    grasp: &Grasp,
    gripper: &GripperModel,
    config: &TrialConfig,
    recorder: &mut McapRecorder,
    recording: &TrialRecording,
) -> Result<TrialReport> {
    recording.validate()?;
    run_trial(object, grasp, gripper, config, Some((recorder, recording)))
}

fn run_trial(
    object: &SimObject,
    grasp: &Grasp,
    gripper: &GripperModel,
    config: &TrialConfig,
    record: Option<(&mut McapRecorder, &TrialRecording)>,
) -> Result<TrialReport> {
    config.validate()?;
    let finite = grasp.pose.translation.vector.iter().all(|v| v.is_finite())
        && grasp.pose.rotation.coords.iter().all(|v| v.is_finite());
    if !finite {
        return Err(SimError::invalid("grasp.pose", "is not finite"));
    }
    let world_from_object = world_from_object(object);
    let world_from_hand = world_from_object * grasp.pose;
    let root_at_grasp = world_from_hand * gripper.root_from_hand.inverse();
    let approach = world_from_hand.rotation * Vector3::x();
    let at_travel =
        |s: f32| Translation3::from(approach * (s - config.approach_distance_m)) * root_at_grasp;
    let q0 = joint_targets(gripper, 0.0);
    let start = at_travel(0.0);
    let scene = Scene::new(object, &world_from_object, gripper, &start, &q0, config);
    let recording = match record {
        Some((recorder, options)) => Some(StepRecorder::begin(
            recorder,
            options,
            config,
            &scene,
            object,
            gripper,
            &Grasp {
                pose: world_from_hand,
                ..*grasp
            },
        )?),
        None => None,
    };
    let mut run = Run {
        scene,
        recording,
        gripper,
        solver_iterations: config.solver_iterations,
        free_motion_iterations: config.free_motion_iterations,
        coupling: Coupling::new(gripper),
        proximal_stop: config.proximal_stop,
        command: 0.0,
        steps: 0,
        reference: None,
        slip: 0.0,
        max_slip: 0.0,
        fingers_touching: 0,
        untouched_steps: 0,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);

    for _ in 0..config.steps(config.settle_s) {
        run.step(&start);
    }

    let mut travel = 0.0;
    let mut blocked = false;
    let approach_steps =
        (config.approach_distance_m / (config.approach_speed_m_s * config.dt_s)).ceil() as u32;
    let step_m = config.approach_speed_m_s * config.dt_s;
    let mut first = 1;
    let mut jumped = 0.0;
    if let Some(clearance) = config.approach_clearance_m {
        let free = run
            .scene
            .free_travel(&approach, config.approach_distance_m, clearance);
        // Whole steps only, so the stepped rest is on the same grid, and
        // never the last one: the grasp pose is always stepped into.
        let skip = ((free / step_m).floor() as u32).min(approach_steps.saturating_sub(1));
        if skip > 0 {
            let s = skip as f32 * step_m;
            run.scene
                .translate_gripper(&(approach * s), &(approach * config.approach_speed_m_s));
            run.steps += skip;
            travel = s;
            jumped = s;
            first = skip + 1;
            if let Some(r) = &mut run.recording {
                r.log_poses(&run.scene, run.steps);
            }
        }
    }
    for k in first..=approach_steps {
        let s =
            (k as f32 * config.approach_speed_m_s * config.dt_s).min(config.approach_distance_m);
        run.step(&at_travel(s));
        travel = s;
        if run.scene.gripper_touches_anything() {
            blocked = s < config.approach_distance_m;
            break;
        }
    }
    let grasp_root = at_travel(travel);

    let close_steps = config.steps(config.close_s).max(1);
    for k in 1..=close_steps {
        run.command = k as f32 / close_steps as f32;
        run.step(&grasp_root);
    }
    for _ in 0..config.steps(config.close_hold_s) {
        run.step(&grasp_root);
    }
    let per_body = run.scene.object_contacts_per_body(gripper.bodies.len());
    let mut per_finger = vec![0u32; gripper.fingers.len()];
    for (b, n) in gripper.bodies.iter().zip(&per_body) {
        if let Some(f) = b.finger {
            per_finger[f] += n;
        }
    }
    let contacts: Vec<FingerContacts> = gripper
        .fingers
        .iter()
        .zip(&per_finger)
        .map(|(f, &points)| FingerContacts {
            finger: f.clone(),
            points,
        })
        .collect();
    let contact_count = per_body.iter().sum();
    let fingers_in_contact = per_finger.iter().filter(|&&n| n > 0).count() as u32;
    let com_closed = run.scene.object_com();
    run.reference = Some(run.scene.body_pose(0).inverse() * Point3::from(com_closed));

    let mut phase = TrialPhase::Close;
    let mut outcome = if contact_count == 0 {
        TrialOutcome::NoContact
    } else if !com_closed.iter().all(|c| c.is_finite()) {
        TrialOutcome::Unstable
    } else {
        TrialOutcome::Held
    };

    if outcome == TrialOutcome::Held {
        outcome = lift_shake_hold(&mut run, &grasp_root, config, &mut rng, &mut phase);
    }
    let object_lift_m = run.scene.object_com().z - com_closed.z;
    let object_height_m = run.scene.object_lowest_z();
    let fingers_in_contact_end = run.scene.fingers_touching_object(gripper);
    if outcome == TrialOutcome::Held && config.pass_rule == PassRule::Lifted {
        outcome = lifted_verdict(
            config.lift_m > 0.0,
            config.min_lift_height_m,
            object_height_m,
            fingers_in_contact_end,
            gripper.fingers.len(),
        );
    }
    let final_joint_values = gripper
        .joints
        .iter()
        .zip(run.scene.joint_values(gripper))
        .map(|(j, value)| JointValue {
            joint: j.name.clone(),
            value,
        })
        .collect();
    let report = TrialReport {
        passed: outcome == TrialOutcome::Held,
        outcome,
        phase_reached: phase,
        slip_m: run.slip,
        max_slip_m: run.max_slip,
        approach_travel_m: travel,
        approach_jumped_m: jumped,
        approach_blocked: blocked,
        contacts,
        contact_count,
        fingers_in_contact,
        object_lift_m,
        object_height_m,
        fingers_in_contact_end,
        final_joint_values,
        steps: run.steps,
    };
    if let Some(r) = run.recording.take() {
        r.finish(&run.scene, run.steps, &report)?;
    }
    Ok(report)
}

fn lift_shake_hold(
    run: &mut Run<'_>,
    grasp_root: &Isometry3<f32>,
    config: &TrialConfig,
    rng: &mut ChaCha8Rng,
    phase: &mut TrialPhase,
) -> TrialOutcome {
    let lifted = |dz: f32, d: Vector3<f32>| Translation3::from(Vector3::z() * dz + d) * grasp_root;
    *phase = TrialPhase::Lift;
    let lift_steps = config.steps(config.lift_s).max(1);
    for k in 1..=lift_steps {
        let u = k as f32 / lift_steps as f32;
        let h = config.lift_m * 0.5 * (1.0 - (std::f32::consts::PI * u).cos());
        run.step(&lifted(h, Vector3::zeros()));
        if let Err(o) = run.measure(config) {
            return o;
        }
    }
    *phase = TrialPhase::Shake;
    if config.shake_count > 0 {
        let cycle_steps = config.steps(1.0 / config.shake_frequency_hz).max(1);
        for _ in 0..config.shake_count {
            let dir = random_direction(rng);
            for k in 1..=cycle_steps {
                let t = k as f32 / cycle_steps as f32;
                let d = dir * (config.shake_amplitude_m * (std::f32::consts::TAU * t).sin());
                run.step(&lifted(config.lift_m, d));
                if let Err(o) = run.measure(config) {
                    return o;
                }
            }
        }
    }
    *phase = TrialPhase::Hold;
    for _ in 0..config.steps(config.hold_s) {
        run.step(&lifted(config.lift_m, Vector3::zeros()));
        if let Err(o) = run.measure(config) {
            return o;
        }
    }
    *phase = TrialPhase::Done;
    TrialOutcome::Held
}

/// A direction uniform on the unit sphere.
fn random_direction(rng: &mut ChaCha8Rng) -> Vector3<f32> {
    let z: f32 = rng.random_range(-1.0..=1.0);
    let phi: f32 = rng.random_range(0.0..std::f32::consts::TAU);
    let r = (1.0 - z * z).max(0.0).sqrt();
    Vector3::new(r * phi.cos(), r * phi.sin(), z)
}
