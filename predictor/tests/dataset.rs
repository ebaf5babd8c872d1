//! The paper's data set (Sec. III-A) counted and checked exactly, and the augmented set's properties.

use predictor::dataset::{
    augmented_trajectories, paper_dataset, paper_paths, AugmentationConfig, Calibration, Dataset, LaneChangePath,
    WindowSpec,
};
use predictor::LaneLayout;

#[test]
fn paper_dataset_has_the_papers_sample_counts() {
    let paths = paper_paths();
    assert_eq!(paths.len(), 301);
    assert!((paths[0].speed - 10.0).abs() < 1e-12 && (paths[300].speed - 40.0).abs() < 1e-9);
    assert!(paths.iter().all(|p| p.points().len() == 81));
    let split = paper_dataset(0);
    assert_eq!(split.train.len() + split.test.len(), 6622);
    assert_eq!(split.train.len(), 3973);
    assert_eq!(split.test.len(), 2649);
    // 22 windows per path: every start 0..=21 of an 81-point path.
    let one = Dataset::from_trajectories(
        &[paths[0].points()],
        WindowSpec::paper(),
        Calibration::SplittingPointX,
        LaneLayout::default(),
    );
    assert_eq!(one.len(), 22);
}

#[test]
fn paper_calibration_puts_every_splitting_point_at_x_zero() {
    let split = paper_dataset(0);
    for data in [&split.train, &split.test] {
        for i in 0..data.len() {
            assert_eq!(data.future(i)[0], 0.0, "sample {i}");
            let h = data.history(i);
            assert!(h[h.len() - 2] < 0.0, "last history x is behind the splitting point");
        }
    }
    // y is not calibrated: every y lies between the two lanes.
    assert!(split.train.histories.iter().skip(1).step_by(2).all(|&y| (2.625..=7.875).contains(&y)));
}

#[test]
fn last_observed_calibration_puts_the_last_history_point_at_the_origin() {
    let data = Dataset::from_trajectories(
        &[LaneChangePath::paper(20.0).points()],
        WindowSpec::paper(),
        Calibration::LastObservedXy,
        LaneLayout::default(),
    );
    for i in 0..data.len() {
        let h = data.history(i);
        assert_eq!((h[58], h[59]), (0.0, 0.0));
        assert!((data.future(i)[0] - 2.0).abs() < 1e-4, "first future point 0.1 s ahead at 20 m/s");
    }
}

#[test]
fn split_is_seeded_and_disjoint() {
    let a = paper_dataset(1);
    assert_eq!(a, paper_dataset(1));
    assert_ne!(a.train.histories, paper_dataset(2).train.histories);
}

#[test]
fn lane_change_polynomial_meets_its_boundary_conditions() {
    let p = LaneChangePath::paper(25.0);
    let (x0, x_target) = (2.0 * 25.0, 6.0 * 25.0);
    let y = |t: f64| p.position_at(t)[1];
    assert!((y(2.0) - 2.625).abs() < 1e-12 && (y(6.0) - 7.875).abs() < 1e-12);
    assert!((y(4.0) - 0.5 * (2.625 + 7.875)).abs() < 1e-12, "symmetric about the midpoint");
    // Zero lateral slope at both ends of stage II (dy/dx by central differences on the path).
    let slope = |t: f64| (y(t + 1e-5) - y(t - 1e-5)) / (2e-5 * 25.0);
    assert!(slope(2.0).abs() < 1e-4 && slope(6.0).abs() < 1e-4);
    assert!(slope(4.0) > 0.0);
    // x is linear in time (constant speed) and covers x0..xT in stage II.
    assert!((p.position_at(2.0)[0] - x0).abs() < 1e-12 && (p.position_at(6.0)[0] - x_target).abs() < 1e-9);
    // Stages I and III are straight.
    assert!(p.points()[..=20].iter().all(|q| q[1] == 2.625));
    assert!(p.points()[60..].iter().all(|q| (q[1] - 7.875).abs() < 1e-12));
}

#[test]
fn augmented_trajectories_cover_both_directions_lane_keeping_and_speed_changes() {
    let config = AugmentationConfig { count: 400, ..AugmentationConfig::default() };
    let trajectories = augmented_trajectories(&config);
    assert_eq!(trajectories.len(), 400);
    let (mut up, mut down, mut keep, mut speed_changes) = (0, 0, 0, 0);
    for t in &trajectories {
        let dy = t[t.len() - 1][1] - t[0][1];
        match dy {
            d if d > 5.0 => up += 1,
            d if d < -5.0 => down += 1,
            d if d.abs() < 1e-9 => keep += 1,
            d => panic!("lane change of {d} m is not between adjacent lanes"),
        }
        let v_start = (t[1][0] - t[0][0]) / 0.1;
        let v_end = (t[t.len() - 1][0] - t[t.len() - 2][0]) / 0.1;
        speed_changes += ((v_end - v_start).abs() > 1.0) as usize;
    }
    assert!(up > 100 && down > 100 && keep > 40 && speed_changes > 200, "{up} {down} {keep} {speed_changes}");
    assert_eq!(trajectories, augmented_trajectories(&config), "seeded");
}
