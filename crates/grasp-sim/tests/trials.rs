//! Trials on a box: grasps that must hold, grasps that must not, and the
//! same seed giving the same report.

mod common;

use common::{side_grasp, test_box};
use grasp_proposal::Grasp;
use grasp_sim::{
    BuiltinGripper, GripperModel, ObjectOptions, PassRule, ProximalStop, SimObject, TrialConfig,
    TrialOutcome, TrialPhase, simulate_grasp, simulate_grasps,
};
use nalgebra::{Point3, Vector3};

fn gripper(kind: BuiltinGripper) -> GripperModel {
    GripperModel::builtin(kind).unwrap()
}

#[test]
fn centred_grasp_holds_with_the_parallel_jaw() {
    let r = simulate_grasp(
        &test_box(0.2),
        &side_grasp(0.0, 0.0),
        &gripper(BuiltinGripper::ParallelJaw),
        &TrialConfig::default(),
    )
    .unwrap();
    assert!(r.passed, "{r:#?}");
    assert_eq!(r.phase_reached, TrialPhase::Done);
    assert_eq!(r.fingers_in_contact, 2, "{r:#?}");
    // Lifted with the hand, not left on the table.
    assert!(r.object_lift_m > 0.08, "{r:#?}");
    assert!(r.max_slip_m < 0.02);
    // Lifted (the box's bottom 10 cm up) and still in both jaws.
    assert!((0.09..0.11).contains(&r.object_height_m), "{r:#?}");
    assert_eq!(r.fingers_in_contact_end, 2, "{r:#?}");
    // Both fingers stopped on the box, not at their closed limit: the opening
    // left between them is the box's width across, between its face width
    // (5 cm, less up to 2 mm of contact penetration per finger under 60 N)
    // and its diagonal (7.1 cm).
    let travel: f32 = r.final_joint_values.iter().map(|j| j.value).sum();
    let opening = 0.085 - travel;
    assert!((0.046..0.071).contains(&opening), "{opening} {r:#?}");
    for j in &r.final_joint_values {
        assert!(j.value < 0.04, "{j:?}");
    }
}

#[test]
fn centred_grasp_holds_four_seconds_without_creeping() {
    // The artefact: a held object creeping in the pads until it
    // drops. Measured slip 0.6 mm at the start of the hold, 0.9 mm after
    // 4 s (largest 2.1 mm, in the shake).
    let config = TrialConfig {
        hold_s: 4.0,
        ..TrialConfig::default()
    };
    let r = simulate_grasp(
        &test_box(0.2),
        &side_grasp(0.0, 0.0),
        &gripper(BuiltinGripper::ParallelJaw),
        &config,
    )
    .unwrap();
    assert!(r.passed, "{r:#?}");
    assert_eq!(r.phase_reached, TrialPhase::Done);
    assert!(r.max_slip_m < 0.005, "{r:#?}");
    assert!(r.object_height_m > 0.09, "{r:#?}");
}

#[test]
fn centred_grasp_holds_with_the_three_finger_gripper() {
    let r = simulate_grasp(
        &test_box(0.2),
        &side_grasp(0.0, 0.01),
        &gripper(BuiltinGripper::ThreeFinger),
        &TrialConfig::default(),
    )
    .unwrap();
    assert!(r.passed, "{r:#?}");
    assert_eq!(r.fingers_in_contact, 3, "{r:#?}");
    assert!(r.object_lift_m > 0.08, "{r:#?}");
}

#[test]
fn centred_grasp_holds_with_the_barrett_hand() {
    let r = simulate_grasp(
        &test_box(0.2),
        &side_grasp(0.0, 0.01),
        &gripper(BuiltinGripper::Barrett),
        &TrialConfig::default(),
    )
    .unwrap();
    assert!(r.passed, "{r:#?}");
    assert!(r.fingers_in_contact >= 2, "{r:#?}");
}

#[test]
fn grasp_beside_the_object_fails() {
    let r = simulate_grasp(
        &test_box(0.2),
        &side_grasp(0.15, 0.0),
        &gripper(BuiltinGripper::ParallelJaw),
        &TrialConfig::default(),
    )
    .unwrap();
    assert!(!r.passed);
    assert_eq!(r.outcome, TrialOutcome::NoContact);
    assert_eq!(r.contact_count, 0);
    // Nothing in the way: the hand reached the grasp pose and closed fully.
    assert!(!r.approach_blocked);
    for j in &r.final_joint_values {
        assert!((j.value - 0.0425).abs() < 0.002, "{j:?}");
    }
}

/// Two contacts of µ = 0.01 under ≤ 60 N hold at most ~1.2 N; the box weighs 1.96 N.
fn slippery(pass_rule: PassRule) -> TrialConfig {
    TrialConfig {
        object_friction: 0.01,
        finger_friction: 0.01,
        pass_rule,
        ..TrialConfig::default()
    }
}

#[test]
fn grasp_beyond_the_friction_limit_drops() {
    let r = simulate_grasp(
        &test_box(0.2),
        &side_grasp(0.0, 0.0),
        &gripper(BuiltinGripper::ParallelJaw),
        &slippery(PassRule::Lifted),
    )
    .unwrap();
    assert!(!r.passed, "{r:#?}");
    assert_eq!(r.outcome, TrialOutcome::Dropped, "{r:#?}");
    assert_eq!(r.fingers_in_contact, 2, "it was touched, then lost: {r:#?}");
    assert!(r.phase_reached >= TrialPhase::Lift);
    assert!(r.object_height_m < 0.05, "{r:#?}");
    // Cut short once the fingers lost it, not run to the end of the hold.
    let full = simulate_grasp(
        &test_box(0.2),
        &side_grasp(0.0, 0.0),
        &gripper(BuiltinGripper::ParallelJaw),
        &TrialConfig::default(),
    )
    .unwrap();
    assert!(r.steps < full.steps, "{} {}", r.steps, full.steps);
}

#[test]
fn grasp_beyond_the_friction_limit_slips_under_the_slip_rule() {
    let r = simulate_grasp(
        &test_box(0.2),
        &side_grasp(0.0, 0.0),
        &gripper(BuiltinGripper::ParallelJaw),
        &slippery(PassRule::Slip),
    )
    .unwrap();
    assert!(!r.passed, "{r:#?}");
    assert_eq!(r.outcome, TrialOutcome::Slipped);
    assert_eq!(r.fingers_in_contact, 2, "it was touched, then lost: {r:#?}");
    assert!(r.phase_reached >= TrialPhase::Lift);
    assert!(r.slip_m > 0.02, "{r:#?}");
}

#[test]
fn heavy_object_with_a_weak_grip_drops() {
    // 2 kg (19.6 N) against a 1.2 N squeeze at µ 0.8: at most ~1.9 N of friction.
    let hand = gripper(BuiltinGripper::ParallelJaw);
    for (rule, outcome) in [
        (PassRule::Lifted, TrialOutcome::Dropped),
        (PassRule::Slip, TrialOutcome::Slipped),
    ] {
        let config = TrialConfig {
            effort_scale: 0.02,
            pass_rule: rule,
            ..TrialConfig::default()
        };
        let r = simulate_grasp(&test_box(2.0), &side_grasp(0.0, 0.0), &hand, &config).unwrap();
        assert!(!r.passed, "{r:#?}");
        assert_eq!(r.outcome, outcome, "{rule:?} {r:#?}");
    }
}

#[test]
fn close_only_trials_pass_on_finger_contact_alone() {
    // No lift phase: the height condition is skipped, two jaws on the box pass.
    let config = TrialConfig {
        lift_m: 0.0,
        lift_s: 0.0,
        shake_count: 0,
        hold_s: 0.0,
        fix_object: true,
        ..TrialConfig::default()
    };
    let hand = gripper(BuiltinGripper::ParallelJaw);
    let r = simulate_grasp(&test_box(0.2), &side_grasp(0.0, 0.0), &hand, &config).unwrap();
    assert!(r.passed, "{r:#?}");
    assert_eq!(r.fingers_in_contact_end, 2, "{r:#?}");
    assert!(r.object_height_m.abs() < 1e-3, "on the table: {r:#?}");
}

#[test]
fn negative_lift_height_is_refused() {
    let config = TrialConfig {
        min_lift_height_m: -0.01,
        ..TrialConfig::default()
    };
    let e = simulate_grasp(
        &test_box(0.2),
        &side_grasp(0.0, 0.0),
        &gripper(BuiltinGripper::ParallelJaw),
        &config,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("min_lift_height_m"), "{e}");
}

#[test]
fn same_seed_same_report_in_batch_and_alone() {
    let object = test_box(0.2);
    let hand = gripper(BuiltinGripper::ParallelJaw);
    let config = TrialConfig {
        seed: 7,
        ..TrialConfig::default()
    };
    let grasps = [
        side_grasp(0.0, 0.0),
        side_grasp(0.15, 0.0),
        side_grasp(0.005, 0.01),
    ];
    let a = simulate_grasps(&object, &grasps, &hand, &config, &|| {});
    let b = simulate_grasps(&object, &grasps, &hand, &config, &|| {});
    let a: Vec<_> = a.into_iter().map(Result::unwrap).collect();
    let b: Vec<_> = b.into_iter().map(Result::unwrap).collect();
    assert_eq!(a, b);
    let alone = simulate_grasp(
        &object,
        &grasps[2],
        &hand,
        &TrialConfig {
            seed: grasp_sim::trial_seed(7, 2),
            ..config
        },
    )
    .unwrap();
    assert_eq!(alone, a[2]);
}

#[test]
fn bad_configuration_is_refused() {
    let config = TrialConfig {
        dt_s: 1.0 / 60.0,
        ..TrialConfig::default()
    };
    let e = simulate_grasp(
        &test_box(0.2),
        &side_grasp(0.0, 0.0),
        &gripper(BuiltinGripper::ParallelJaw),
        &config,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("dt_s"), "{e}");
}

#[test]
fn jumping_the_approach_free_flight_keeps_every_outcome() {
    let hand = gripper(BuiltinGripper::ParallelJaw);
    let stepped = TrialConfig {
        approach_clearance_m: None,
        ..TrialConfig::default()
    };
    let step_m = stepped.approach_speed_m_s * stepped.dt_s;
    for (grasp, outcome) in [
        (side_grasp(0.0, 0.0), TrialOutcome::Held),
        (side_grasp(0.15, 0.0), TrialOutcome::NoContact),
    ] {
        let a = simulate_grasp(&test_box(0.2), &grasp, &hand, &stepped).unwrap();
        let b = simulate_grasp(&test_box(0.2), &grasp, &hand, &TrialConfig::default()).unwrap();
        assert_eq!((a.outcome, b.outcome), (outcome, outcome));
        assert_eq!(a.approach_jumped_m, 0.0);
        // Nothing within a finger's reach of the box for the first ~15 cm.
        assert!(b.approach_jumped_m > 0.12, "{b:#?}");
        assert_eq!(a.steps, b.steps);
        assert!((a.approach_travel_m - b.approach_travel_m).abs() <= step_m);
        assert_eq!(a.fingers_in_contact, b.fingers_in_contact);
        assert!(
            (a.object_lift_m - b.object_lift_m).abs() < 0.005,
            "{a:#?} {b:#?}"
        );
    }
}

#[test]
fn every_hand_jumps_its_free_flight_even_close_above_the_table() {
    // Their lower fingers start within the 1 cm clearance of the table top
    // and move level with it: a gap that does not close must not stop the jump.
    for kind in [BuiltinGripper::ThreeFinger, BuiltinGripper::Barrett] {
        let r = simulate_grasp(
            &test_box(0.2),
            &side_grasp(0.0, 0.01),
            &gripper(kind),
            &TrialConfig::default(),
        )
        .unwrap();
        assert!(r.passed, "{kind:?} {r:#?}");
        assert!(r.approach_jumped_m > 0.1, "{kind:?} {r:#?}");
    }
}

#[test]
fn a_fixed_object_stops_the_fingers_where_they_meet_it() {
    // A 5 g box: dynamic, the closing fingers shove it about; fixed, as GraspIt! closes on a
    // static body, both fingers stop on its faces and it stays where it stood.
    let config = TrialConfig {
        lift_m: 0.0,
        lift_s: 0.0,
        shake_count: 0,
        hold_s: 0.0,
        fix_object: true,
        ..TrialConfig::default()
    };
    let r = simulate_grasp(
        &test_box(0.005),
        &side_grasp(0.01, 0.0),
        &gripper(BuiltinGripper::ParallelJaw),
        &config,
    )
    .unwrap();
    assert_eq!(r.fingers_in_contact, 2, "{r:#?}");
    assert!(r.object_lift_m.abs() < 1e-6, "{r:#?}");
    // The box 1 cm off the hand's centre: both fingers stop on its faces, 5 cm apart less
    // the contacts' sinking into a body that cannot give way (under 1 cm), not closed.
    let opening = 0.085 - r.final_joint_values.iter().map(|j| j.value).sum::<f32>();
    assert!((0.04..0.062).contains(&opening), "{opening} {r:#?}");
    let lifted = TrialConfig {
        lift_m: 0.1,
        ..config
    };
    let e = simulate_grasp(
        &test_box(0.005),
        &side_grasp(0.0, 0.0),
        &gripper(BuiltinGripper::ParallelJaw),
        &lifted,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("fix_object"), "{e}");
}

/// A top grasp of a short lying box with the 3-finger gripper: only the
/// fingertips (12 cm from the palm) reach it, 1 cm above the table.
fn fingertip_trial(rule: ProximalStop) -> grasp_sim::TrialReport {
    let size = [0.10, 0.07, 0.04];
    let object = SimObject::from_mesh(
        &common::box_mesh(size),
        &ObjectOptions {
            density_kg_m3: 0.15 / (size[0] * size[1] * size[2]),
            ..ObjectOptions::default()
        },
    )
    .unwrap();
    let palm_z = -0.5 * size[2] + 0.01 + 0.12;
    let grasp = Grasp::from_axes(
        Point3::new(0.0, 0.0, palm_z),
        -Vector3::z(),
        Vector3::y(),
        0.07,
    )
    .unwrap();
    let config = TrialConfig {
        proximal_stop: rule,
        ..TrialConfig::default()
    };
    simulate_grasp(
        &object,
        &grasp,
        &gripper(BuiltinGripper::ThreeFinger),
        &config,
    )
    .unwrap()
}

#[test]
fn a_fingertip_contact_stops_the_finger_and_the_tips_lift_a_short_box() {
    let r = fingertip_trial(ProximalStop::Fingertip);
    assert!(r.passed, "{r:#?}");
    // Under the own-link rule the joints behind the tips curl on and drag
    // them up the box's sides and over its top.
    let r = fingertip_trial(ProximalStop::OwnLink);
    assert!(!r.passed, "{r:#?}");
}

#[test]
fn a_centred_side_grasp_wraps_under_either_proximal_rule() {
    // Its phalanges meet the box's sides before the tips can: no fingertip grip.
    for rule in [ProximalStop::Fingertip, ProximalStop::OwnLink] {
        let config = TrialConfig {
            proximal_stop: rule,
            ..TrialConfig::default()
        };
        let r = simulate_grasp(
            &test_box(0.2),
            &side_grasp(0.0, 0.01),
            &gripper(BuiltinGripper::ThreeFinger),
            &config,
        )
        .unwrap();
        assert!(r.passed && r.fingers_in_contact == 3, "{rule:?} {r:#?}");
    }
}
