//! Many trials at once on rayon, in a deterministic order: report `i` is
//! grasp `i`'s, and its shake seed is [`trial_seed`]`(config.seed, i)`
//! whatever the thread count. [`simulate_grasps_recorded`] runs the same
//! trials one after another into one recording. [`GraspTrials`] is the one
//! call on top: a gripper and an object mesh set up once, then trials of any
//! list of grasps (or of grasps it samples for the gripper).

use cloud::TriangleMesh;
use grasp_proposal::{AntipodalConfig, Grasp, SupportPlane, propose_antipodal};
use rayon::prelude::*;

use crate::error::{Result, SimError};
use crate::gripper::GripperModel;
use crate::object::{ObjectOptions, SimObject};
use crate::record::McapRecorder;
use crate::trial::{TrialConfig, TrialReport, simulate_grasp, simulate_grasp_recorded};
use crate::trial_record::TrialRecording;

/// Recording time between one trial's last step and the next trial's
/// start in [`simulate_grasps_recorded`], nanoseconds (0.5 s).
pub const RECORDING_GAP_NS: u64 = 500_000_000;

/// The seed of trial `index` of a batch seeded `seed` (SplitMix64 of both).
pub fn trial_seed(seed: u64, index: usize) -> u64 {
    let mut z = seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One trial per grasp, in parallel; `on_done` is called once per finished
/// trial (from any thread; for progress bars).
pub fn simulate_grasps(
    object: &SimObject,
    grasps: &[Grasp],
    gripper: &GripperModel,
    config: &TrialConfig,
    on_done: &(dyn Fn() + Sync),
) -> Vec<Result<TrialReport>> {
    grasps
        .par_iter()
        .enumerate()
        .map(|(i, g)| {
            let config = TrialConfig {
                seed: trial_seed(config.seed, i),
                ..*config
            };
            let r = simulate_grasp(object, g, gripper, &config);
            on_done();
            r
        })
        .collect()
}

/// A trial of [`simulate_grasps_recorded`] and where it lies on the
/// recording's timeline (nanoseconds).
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedTrial {
    /// Start of the trial on the recording's timeline, nanoseconds.
    pub start_ns: u64,
    /// End of the trial on the recording's timeline, nanoseconds.
    pub end_ns: u64,
    /// The trial's result.
    pub report: TrialReport,
}

/// [`simulate_grasps`], one trial at a time, each recorded into `recorder`
/// on one continuous timeline: trial 0 starts at 0, trial `i + 1`
/// [`RECORDING_GAP_NS`] after trial `i`'s last step; poses at `rate_hz` of
/// simulated time. The reports equal [`simulate_grasps`]'s. The first error
/// (an invalid grasp or a failed write) ends the batch.
pub fn simulate_grasps_recorded(
    object: &SimObject,
    grasps: &[Grasp],
    gripper: &GripperModel,
    config: &TrialConfig,
    recorder: &mut McapRecorder,
    rate_hz: f32,
    on_done: &dyn Fn(),
) -> Result<Vec<RecordedTrial>> {
    let mut start_ns = 0;
    let mut out = Vec::with_capacity(grasps.len());
    for (i, g) in grasps.iter().enumerate() {
        let config = TrialConfig {
            seed: trial_seed(config.seed, i),
            ..*config
        };
        let recording = TrialRecording {
            start_ns,
            rate_hz,
            label: format!("trial {i}"),
        };
        let report = simulate_grasp_recorded(object, g, gripper, &config, recorder, &recording)?;
        let end_ns = recording.end_ns(&report, &config);
        out.push(RecordedTrial {
            start_ns,
            end_ns,
            report,
        });
        start_ns = end_ns + RECORDING_GAP_NS;
        on_done();
    }
    Ok(out)
}

/// One call per job: a gripper and an object set up once ([`GraspTrials::new`]), then
/// [`GraspTrials::run`] a list of grasps, each one trial of the protocol ([`crate::trial`]).
/// It is [`simulate_grasps`] (and [`simulate_grasps_recorded`]) with the object built from
/// a mesh and the thread count set in one place ([`GraspTrials::with_threads`]).
pub struct GraspTrials {
    gripper: GripperModel,
    mesh: TriangleMesh,
    object: SimObject,
    config: TrialConfig,
    /// `None`: the current rayon pool of whoever runs the trials.
    pool: Option<rayon::ThreadPool>,
}

impl GraspTrials {
    /// Trials of `gripper` on the object `mesh` (metres, the grasps' frame; it stands on a
    /// table under its lowest point) with the default [`ObjectOptions`] and the default
    /// protocol ([`TrialConfig::default`]), on the caller's rayon pool.
    ///
    /// Errors: a mesh that cannot be simulated ([`SimObject::from_mesh`]).
    pub fn new(gripper: GripperModel, mesh: &TriangleMesh) -> Result<GraspTrials> {
        GraspTrials::with_object_options(gripper, mesh, &ObjectOptions::default())
    }

    /// [`GraspTrials::new`] with the object's density and collider chosen by `options`.
    pub fn with_object_options(
        gripper: GripperModel,
        mesh: &TriangleMesh,
        options: &ObjectOptions,
    ) -> Result<GraspTrials> {
        Ok(GraspTrials {
            object: SimObject::from_mesh(mesh, options)?,
            mesh: mesh.clone(),
            gripper,
            config: TrialConfig::default(),
            pool: None,
        })
    }

    /// The protocol of every trial; [`GraspTrials::run`] replaces its `seed`.
    pub fn with_config(mut self, config: TrialConfig) -> GraspTrials {
        self.config = config;
        self
    }

    /// The same trials on a pool of `threads` worker threads of their own (trials run side
    /// by side; the reports do not depend on the count).
    ///
    /// Errors: `threads` is 0, or the threads cannot be started.
    pub fn with_threads(mut self, threads: usize) -> Result<GraspTrials> {
        if threads == 0 {
            return Err(SimError::invalid("threads", "expected at least 1"));
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| SimError::invalid("threads", e.to_string()))?;
        self.pool = Some(pool);
        Ok(self)
    }

    /// One trial per grasp (object frame, metres, GPG hand frame), report `i` grasp `i`'s,
    /// trial `i` shaken with [`trial_seed`]`(seed, i)`.
    ///
    /// Errors: the first grasp (by index) whose trial fails, e.g. an invalid grasp, as
    /// [`SimError::Trial`].
    pub fn run(&self, grasps: &[Grasp], seed: u64) -> Result<Vec<TrialReport>> {
        self.run_with_progress(grasps, seed, &|| {})
    }

    /// [`GraspTrials::run`], calling `on_done` once per finished trial (from any thread;
    /// for progress bars).
    pub fn run_with_progress(
        &self,
        grasps: &[Grasp],
        seed: u64,
        on_done: &(dyn Fn() + Sync),
    ) -> Result<Vec<TrialReport>> {
        let config = self.seeded(seed);
        self.install(|| simulate_grasps(&self.object, grasps, &self.gripper, &config, on_done))
            .into_iter()
            .enumerate()
            .map(|(index, r)| {
                r.map_err(|e| SimError::Trial {
                    index,
                    source: Box::new(e),
                })
            })
            .collect()
    }

    /// [`GraspTrials::run`], one trial after another, each recorded into `recorder` on
    /// one timeline with poses at `rate_hz` of simulated time
    /// ([`simulate_grasps_recorded`]); the reports equal [`GraspTrials::run`]'s.
    pub fn run_recorded(
        &self,
        grasps: &[Grasp],
        seed: u64,
        recorder: &mut McapRecorder,
        rate_hz: f32,
        on_done: &dyn Fn(),
    ) -> Result<Vec<RecordedTrial>> {
        let config = self.seeded(seed);
        simulate_grasps_recorded(
            &self.object,
            grasps,
            &self.gripper,
            &config,
            recorder,
            rate_hz,
            on_done,
        )
    }

    /// Up to `n` antipodal grasps (`grasp_proposal::propose_antipodal`, seeded `seed`) on
    /// the mesh for the gripper's own hand ([`GripperModel::planning_hand`], the default
    /// hand when it has none), spread evenly over the sampler's output (it lists each
    /// contact pair's approaches together, so the first `n` would cover only a few pairs).
    /// The hand keeps above the table the object stands on, from the grasp back to where
    /// the trial's approach starts. Fewer than `n`, or none, when the sampler finds fewer.
    ///
    /// Errors: the sampler's ([`SimError::Sampling`]).
    pub fn sample_grasps(&self, n: usize, seed: u64) -> Result<Vec<Grasp>> {
        let hand = self.gripper.planning_hand().unwrap_or_default();
        let config = AntipodalConfig {
            num_samples: (10 * n).max(200),
            num_cone_samples: 2,
            seed,
            support: Some(SupportPlane::table(
                self.object.aabb_min.z,
                self.config.approach_distance_m,
            )),
            ..AntipodalConfig::default()
        };
        let found = self
            .install(|| propose_antipodal(&self.mesh, &hand, &config))
            .map_err(SimError::Sampling)?;
        let m = found.grasps.len();
        Ok((0..n.min(m))
            .map(|i| found.grasps[i * m / n.min(m)])
            .collect())
    }

    /// The simulated object.
    pub fn object(&self) -> &SimObject {
        &self.object
    }

    /// The gripper.
    pub fn gripper(&self) -> &GripperModel {
        &self.gripper
    }

    /// The protocol (its seed is replaced by each run's).
    pub fn config(&self) -> &TrialConfig {
        &self.config
    }

    fn seeded(&self, seed: u64) -> TrialConfig {
        TrialConfig {
            seed,
            ..self.config
        }
    }

    fn install<T: Send>(&self, job: impl FnOnce() -> T + Send) -> T {
        match &self.pool {
            Some(pool) => pool.install(job),
            None => job(),
        }
    }
}
