//! Pure-Rust GRU inference: weight files, rejection of bad files, resampling, the shipped model.

use predictor::{
    resample, GruConfig, GruPredictor, GruWeights, LaneLayout, PredictionRequest, PredictorError, TrajectoryPredictor,
    CONFIG_KEY,
};
use rand::{Rng, SeedableRng};

/// The paper's road, which the shipped (road-aware) model reads.
const PAPER_ROAD: LaneLayout = LaneLayout { lane_count: 3, lane_width: 5.25 };

fn shipped_bytes() -> Vec<u8> {
    std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/models/gru_default.safetensors")).unwrap()
}

fn straight_history(v: f64, y: f64) -> Vec<[f64; 2]> {
    (0..30).map(|i| [100.0 + v * 0.1 * i as f64, y]).collect()
}

#[test]
fn weights_round_trip_through_safetensors() {
    let weights = GruWeights::from_bytes(&shipped_bytes()).unwrap();
    let dir = std::env::temp_dir().join(format!("lanechange-weights-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("model.safetensors");
    weights.save(&path).unwrap();
    let back = GruWeights::load(&path).unwrap();
    assert_eq!(back, weights);
    let h = straight_history(20.0, 7.875);
    let a = GruPredictor::from_weights(&weights).unwrap().predict_batch(&[&h], Some(&PAPER_ROAD)).unwrap();
    let b = GruPredictor::load(&path).unwrap().predict_batch(&[&h], Some(&PAPER_ROAD)).unwrap();
    assert_eq!(a, b);
    // PyTorch's names and gate layout are in the file.
    for name in
        ["encoder.weight_ih_l0", "encoder.weight_hh_l0", "encoder.bias_ih_l0", "decoder.bias_hh_l0", "head.weight"]
    {
        assert!(weights.tensors.contains_key(name), "{name}");
    }
    let h = weights.config.hidden;
    // Inputs: x, y displacements and the lane offset.
    assert_eq!(weights.tensors["encoder.weight_ih_l0"].0, vec![3 * h, 3]);
    assert_eq!(back.training_data, weights.training_data, "the training data's record survives a save");
    assert!(weights.training_data.is_some());
    // Saving is deterministic (sorted header), and the shipped file is exactly what a save writes.
    assert_eq!(weights.to_bytes().unwrap(), shipped_bytes());
}

#[test]
fn corrupt_truncated_and_mismatched_files_are_rejected() {
    let bytes = shipped_bytes();
    let expect_weights_error = |b: &[u8], needle: &str| match GruPredictor::from_bytes(b) {
        Err(PredictorError::Weights(msg)) => assert!(msg.contains(needle), "{msg}"),
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("accepted a bad file ({needle})"),
    };
    expect_weights_error(&bytes[..bytes.len() - 100], "corrupt");
    expect_weights_error(&bytes[..6], "corrupt");
    expect_weights_error(b"definitely not a model", "corrupt");

    let mut weights = GruWeights::from_bytes(&bytes).unwrap();
    weights.tensors.remove("head.bias");
    expect_weights_error(&weights.to_bytes().unwrap(), "missing tensor `head.bias`");

    let mut weights = GruWeights::from_bytes(&bytes).unwrap();
    weights.config.hidden += 1;
    expect_weights_error(&weights.to_bytes().unwrap(), "shape");

    let mut weights = GruWeights::from_bytes(&bytes).unwrap();
    weights.tensors.get_mut("head.weight").unwrap().1[0] = f32::NAN;
    expect_weights_error(&weights.to_bytes().unwrap(), "non-finite");

    // No config in the metadata.
    let header_len = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    // Same length, so the 8-byte header size stays valid.
    let other_key: String = CONFIG_KEY.chars().map(|c| if c == '.' { c } else { 'x' }).collect();
    let header = std::str::from_utf8(&bytes[8..8 + header_len]).unwrap().replace(CONFIG_KEY, &other_key);
    let mut patched = bytes[..8].to_vec();
    patched.extend_from_slice(header.as_bytes());
    patched.extend_from_slice(&bytes[8 + header_len..]);
    expect_weights_error(&patched, "metadata key");

    let mut weights = GruWeights::from_bytes(&bytes).unwrap();
    weights.config.target_std = [0.0, 1.0];
    assert!(GruPredictor::from_bytes(&weights.to_bytes().unwrap()).is_err());
    assert!(GruPredictor::load(std::path::Path::new("/nonexistent/model.safetensors")).is_err());
}

#[test]
fn resample_interpolates_between_the_current_point_and_the_future() {
    let future: Vec<[f64; 2]> = (1..=30).map(|i| [i as f64, 2.0 * i as f64]).collect();
    let r = resample([0.0, 0.0], &future, 0.1, 10, 0.2);
    assert_eq!(r.len(), 10);
    for (k, p) in r.iter().enumerate() {
        let expected = 2.0 * (k + 1) as f64;
        assert!((p[0] - expected).abs() < 1e-12 && (p[1] - 2.0 * expected).abs() < 1e-12);
    }
    let r = resample([0.0, 0.0], &future, 0.1, 3, 0.15);
    assert!((r[0][0] - 1.5).abs() < 1e-12 && (r[2][0] - 4.5).abs() < 1e-12);
    // Past the last point: linear extrapolation of the last segment.
    let r = resample([0.0, 0.0], &future, 0.1, 1, 3.2);
    assert!((r[0][0] - 32.0).abs() < 1e-9);
}

#[test]
fn shipped_model_continues_straight_driving_and_lane_changes() {
    let mut gru = GruPredictor::shipped();
    for (v, y) in [(12.0, 2.625), (20.0, 7.875), (35.0, 13.125)] {
        let h = straight_history(v, y);
        let future = gru.predict_batch(&[&h], Some(&PAPER_ROAD)).unwrap().remove(0);
        assert_eq!(future.len(), 30);
        let end = future[29];
        assert!(
            (end[0] - (h[29][0] + 3.0 * v)).abs() < 1.0,
            "v = {v}: x after 3 s {} vs {}",
            end[0],
            h[29][0] + 3.0 * v
        );
        assert!((end[1] - y).abs() < 0.3, "v = {v}: y after 3 s {}", end[1]);
    }
    // Halfway through the paper's lane change the model finishes it in the target lane.
    let path = predictor::dataset::LaneChangePath::paper(20.0).points();
    let history = &path[11..41]; // ends at t = 4 s, the manoeuvre's midpoint
    let request = PredictionRequest::new(history, 0.1, 0.0, 20.0, 10, 0.2).with_lanes(PAPER_ROAD);
    let predicted = gru.predict(&request).unwrap();
    // MPC step k (0.2 k s ahead) is path point 40 + 2 k.
    for k in 1..=10 {
        let (p, truth) = (predicted[k - 1], path[40 + 2 * k]);
        assert!((p[0] - truth[0]).abs() < 0.3 && (p[1] - truth[1]).abs() < 0.3, "k = {k}: {p:?} vs {truth:?}");
    }
    assert_eq!(gru.name(), "gru");
}

#[test]
fn gru_requests_are_validated() {
    let mut gru = GruPredictor::shipped();
    let h = straight_history(20.0, 7.875);
    let mut request = PredictionRequest::new(&h, 0.2, 0.0, 20.0, 10, 0.2).with_lanes(PAPER_ROAD);
    assert!(gru.predict(&request).unwrap_err().to_string().contains("history_dt_s"));
    request.history_dt_s = 0.1;
    request.history = &h[..10];
    assert!(gru.predict(&request).unwrap_err().to_string().contains("reads 30 points, got 10"));
    let mut bad = h.clone();
    bad[3][0] = f64::NAN;
    request.history = &bad;
    assert!(gru.predict(&request).is_err());
    // The shipped model reads the road: a request without it is refused, one with a bad road too.
    request.history = &h;
    request.lanes = None;
    assert!(gru.predict(&request).unwrap_err().to_string().contains("lanes"));
    request.lanes = Some(LaneLayout { lane_count: 0, lane_width: 5.25 });
    assert!(gru.predict(&request).unwrap_err().to_string().contains("lanes.lane_count"));
    request.lanes = Some(LaneLayout { lane_count: 3, lane_width: f64::NAN });
    assert!(gru.predict(&request).unwrap_err().to_string().contains("lanes.lane_width"));
    assert_eq!(GruConfig::seq2seq(32).validate(), Ok(()));
    assert!(GruConfig { hidden: 0, ..GruConfig::seq2seq(32) }.validate().is_err());
}

#[test]
fn batched_inference_equals_one_at_a_time() {
    let gru = GruPredictor::shipped();
    let histories: Vec<Vec<[f64; 2]>> =
        (0..7).map(|i| straight_history(10.0 + 3.0 * i as f64, 2.625 + 0.5 * i as f64)).collect();
    let refs: Vec<&[[f64; 2]]> = histories.iter().map(|h| h.as_slice()).collect();
    let one_thread = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let batched = one_thread.install(|| gru.predict_batch(&refs, Some(&PAPER_ROAD))).unwrap();
    for (h, b) in histories.iter().zip(&batched) {
        let single = gru.predict_batch(&[h.as_slice()], Some(&PAPER_ROAD)).unwrap().remove(0);
        for (p, q) in single.iter().zip(b) {
            assert!((p[0] - q[0]).abs() < 1e-4 && (p[1] - q[1]).abs() < 1e-4);
        }
    }
}

/// A batch split over a rayon pool answers what one thread does, bit for bit, whatever the pool's size,
/// in every batch entry point; and a bad history is still named by its place in the whole batch.
#[test]
fn a_batch_split_over_the_pool_answers_what_one_thread_does() {
    let gru = GruPredictor::shipped();
    let histories: Vec<Vec<[f64; 2]>> = (0..23)
        .map(|s| (0..30).map(|i| [2.0 * i as f64 + s as f64, 2.625 + 0.01 * (i * (s % 5)) as f64]).collect())
        .collect();
    let refs: Vec<&[[f64; 2]]> = histories.iter().map(|h| h.as_slice()).collect();
    let requests: Vec<PredictionRequest<'_>> =
        refs.iter().map(|h| PredictionRequest::new(h, 0.1, 0.0, 20.0, 10, 0.2).with_lanes(PAPER_ROAD)).collect();
    let calibrated: Vec<Vec<[f32; 2]>> = histories
        .iter()
        .map(|h| h.iter().map(|p| [(p[0] - h[29][0]) as f32, (p[1] - 2.625) as f32]).collect())
        .collect();
    let calibrated_refs: Vec<&[[f32; 2]]> = calibrated.iter().map(|h| h.as_slice()).collect();
    let centers = vec![0.0_f32; calibrated.len()];
    let pool = |threads: usize| rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a pool");
    let answers = |threads: usize| {
        pool(threads).install(|| {
            (
                gru.predict_batch(&refs, Some(&PAPER_ROAD)).expect("valid histories"),
                gru.predict_requests(&requests).expect("valid requests"),
                gru.forward_calibrated(&calibrated_refs, &centers).expect("valid histories"),
            )
        })
    };
    type Answers = (Vec<Vec<[f64; 2]>>, Vec<Vec<[f64; 2]>>, Vec<Vec<[f32; 2]>>);
    let bits = |(batch, requests, calibrated): Answers| {
        let wide = batch.iter().chain(&requests).flatten().flatten().map(|v| v.to_bits());
        let narrow = calibrated.iter().flatten().flatten().map(|v| u64::from(v.to_bits()));
        wide.chain(narrow).collect::<Vec<u64>>()
    };
    let one_thread = bits(answers(1));
    for threads in [2, 3, 5] {
        assert!(bits(answers(threads)) == one_thread, "{threads} threads");
    }
    let mut with_a_short_one = refs.clone();
    with_a_short_one[17] = &histories[17][..20];
    for threads in [1, 3] {
        let error = pool(threads).install(|| gru.predict_batch(&with_a_short_one, Some(&PAPER_ROAD))).unwrap_err();
        assert!(error.to_string().contains("sample 17: needs 30 points, got 20"), "{error}");
    }
}

/// Random histories (straight, swerving, leaving the road, on roads of 1 to 5 lanes of 3 to 6 m): every
/// predicted point is on the road.
#[test]
fn predictions_stay_on_the_road_for_random_histories() {
    let gru = GruPredictor::shipped();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut clamped = 0;
    for _ in 0..300 {
        let lanes = LaneLayout { lane_count: rng.random_range(1..=5), lane_width: rng.random_range(3.0..6.0) };
        let (mut x, mut y) = (rng.random_range(-50.0..50.0), rng.random_range(0.0..lanes.width()));
        let (v, mut vy) = (rng.random_range(0.0..40.0), rng.random_range(-3.0..3.0));
        let history: Vec<[f64; 2]> = (0..30)
            .map(|_| {
                vy += rng.random_range(-2.0..2.0);
                x += 0.1 * v;
                y += 0.1 * vy;
                [x, y]
            })
            .collect();
        let future = gru.predict_batch(&[&history], Some(&lanes)).unwrap().remove(0);
        for p in &future {
            assert!(
                p[0].is_finite() && (0.0..=lanes.width()).contains(&p[1]),
                "{p:?} off a road {} m wide",
                lanes.width()
            );
        }
        clamped += future.iter().any(|p| p[1] == 0.0 || p[1] == lanes.width()) as usize;
    }
    assert!(clamped > 0, "some of these histories head off the road, so some predictions are held at its edge");
}

/// Mirror averaging makes the model exactly equivariant under reflection about a lane centre: a mirrored
/// history gets the mirrored prediction, and a TV driving straight along a lane stays on its line;
/// without the averaging the same network is off by centimetres.
#[test]
fn lateral_mirror_averaging_is_exactly_equivariant() {
    let mut weights = GruWeights::from_bytes(&shipped_bytes()).unwrap();
    weights.config.lateral_mirror_averaging = true;
    let averaged = GruPredictor::from_weights(&weights).unwrap();
    weights.config.lateral_mirror_averaging = false;
    let plain = GruPredictor::from_weights(&weights).unwrap();
    let centre = PAPER_ROAD.lane_center(1);
    let mut worst_plain = 0.0f64;
    for v in [10.0, 13.0, 15.0, 17.0, 25.0, 35.0] {
        let h = straight_history(v, centre);
        let future = averaged.predict_batch(&[&h], Some(&PAPER_ROAD)).unwrap().remove(0);
        assert!(future.iter().all(|p| (p[1] - centre).abs() < 1e-5), "v = {v}: {future:?}");
        let future = plain.predict_batch(&[&h], Some(&PAPER_ROAD)).unwrap().remove(0);
        worst_plain = future.iter().fold(worst_plain, |w, p| w.max((p[1] - centre).abs()));
    }
    assert!(worst_plain > 1e-3, "the network alone is not exactly symmetric ({worst_plain} m)");
    // A lane change up from the middle lane in progress and its mirror image (down) about its centre.
    let path = predictor::dataset::LaneChangePath {
        y_start: centre,
        y_target: centre + 5.25,
        ..predictor::dataset::LaneChangePath::paper(20.0)
    };
    let up: Vec<[f64; 2]> = path.points()[5..35].to_vec();
    let down: Vec<[f64; 2]> = up.iter().map(|p| [p[0], 2.0 * centre - p[1]]).collect();
    let (f_up, f_down) = (
        averaged.predict_batch(&[&up], Some(&PAPER_ROAD)).unwrap(),
        averaged.predict_batch(&[&down], Some(&PAPER_ROAD)).unwrap(),
    );
    for (p, q) in f_up[0].iter().zip(&f_down[0]) {
        assert!((p[0] - q[0]).abs() < 1e-4 && (p[1] - (2.0 * centre - q[1])).abs() < 1e-4, "{p:?} vs mirrored {q:?}");
    }
}

/// The calibrated entry point refuses what would otherwise index out of range or be read as a lane
/// centre of zero: a short history, and a road-aware model without the lane centres.
#[test]
fn calibrated_inference_refuses_short_histories_and_missing_lane_centres() {
    let gru = GruPredictor::shipped();
    let history: Vec<[f32; 2]> = (0..30).map(|i| [i as f32 - 29.0, 0.0]).collect();
    let err = gru.forward_calibrated(&[&history[..10]], &[0.0]).unwrap_err();
    assert!(err.to_string().contains("needs 30 points"), "{err}");
    let err = gru.forward_calibrated(&[&history], &[]).unwrap_err();
    assert!(err.to_string().contains("lane_centers_y"), "{err}");
    assert_eq!(gru.forward_calibrated(&[&history], &[0.0]).unwrap()[0].len(), 30);
}
