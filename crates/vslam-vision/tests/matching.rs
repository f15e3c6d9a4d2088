//! Active search: the χ² ellipse bounds the candidates whatever their appearance, the
//! ratio test refuses ambiguity, the assignment is one-to-one, and bad inputs are
//! skipped or refused.

mod common;

use common::Rng;
use nalgebra::{Matrix2, Vector2};
use proptest::prelude::*;
use vslam_vision::{
    Corner, Match, MatchOptions, Patch, Prediction, VisionError, match_predictions, ncc,
};

/// A patch of radius 2 from a seed; `noise` in [0, 1] blends in another pattern.
fn patch(seed: u64, noise: f32) -> Patch {
    let mut a = Rng(seed * 2 + 1);
    let mut b = Rng(seed * 2 + 1_000_003);
    let values = (0..25)
        .map(|_| (1.0 - noise) * a.uniform() as f32 + noise * b.uniform() as f32)
        .collect();
    Patch::from_intensities(2, values).unwrap()
}

fn corner(x: f64, y: f64) -> Corner {
    Corner {
        x,
        y,
        response: 1.0,
    }
}

fn prediction(id: u64, x: f64, y: f64, s: Matrix2<f64>) -> Prediction {
    Prediction {
        id,
        z: Vector2::new(x, y),
        s,
    }
}

#[test]
fn a_corner_outside_the_ellipse_is_never_chosen_however_similar() {
    let template = patch(1, 0.0);
    // S = diag(100, 1): the 99 % ellipse reaches ±30 px in u but only ±3 px in v.
    let p = prediction(7, 100.0, 100.0, Matrix2::new(100.0, 0.0, 0.0, 1.0));
    let corners = [corner(100.0, 104.0), corner(120.0, 100.5)];
    let near_copy = patch(1, 0.15);
    assert!(ncc(&template, &near_copy) < 1.0 && ncc(&template, &near_copy) > 0.9);
    let patches = [Some(template.clone()), Some(near_copy)];
    let m = match_predictions(
        &[p],
        &[&template],
        &corners,
        &patches,
        &MatchOptions::default(),
    )
    .unwrap();
    // The exact copy is 4 px away (d² = 16), the similar one 20 px away (d² = 4.25).
    assert_eq!(m.len(), 1);
    assert_eq!(m[0].corner, 1);
    assert!((m[0].mahalanobis2 - 4.25).abs() < 1e-9);
    // With only the outside corner there is no match at all.
    let m = match_predictions(
        &[p],
        &[&template],
        &corners[..1],
        &patches[..1],
        &MatchOptions::default(),
    )
    .unwrap();
    assert!(m.is_empty());
}

#[test]
fn the_search_is_clipped_to_max_search_px() {
    let template = patch(2, 0.0);
    let p = prediction(0, 0.0, 0.0, Matrix2::identity() * 1e4);
    let corners = [corner(70.0, 0.0)];
    let patches = [Some(template.clone())];
    let opts = MatchOptions::default();
    assert!(
        match_predictions(&[p], &[&template], &corners, &patches, &opts)
            .unwrap()
            .is_empty()
    );
    let wide = MatchOptions {
        max_search_px: 80.0,
        ..opts
    };
    assert_eq!(
        match_predictions(&[p], &[&template], &corners, &patches, &wide)
            .unwrap()
            .len(),
        1
    );
}

#[test]
fn the_ratio_test_refuses_two_equally_good_candidates() {
    let template = patch(3, 0.0);
    let p = prediction(0, 50.0, 50.0, Matrix2::identity() * 25.0);
    let corners = [corner(45.0, 50.0), corner(55.0, 50.0)];
    let same = [Some(patch(3, 0.1)), Some(patch(3, 0.1))];
    let opts = MatchOptions::default();
    assert!(
        match_predictions(&[p], &[&template], &corners, &same, &opts)
            .unwrap()
            .is_empty()
    );
    // A clearly worse second candidate lets the best one through.
    let distinct = [Some(patch(3, 0.1)), Some(patch(3, 0.6))];
    let (s1, s2) = (
        ncc(&template, distinct[0].as_ref().unwrap()),
        ncc(&template, distinct[1].as_ref().unwrap()),
    );
    assert!((1.0 - s1) < 0.81 * (1.0 - s2), "{s1} {s2}");
    let m = match_predictions(&[p], &[&template], &corners, &distinct, &opts).unwrap();
    assert_eq!(m.iter().map(|m| m.corner).collect::<Vec<_>>(), vec![0]);
    // And below min_score nothing is accepted.
    let strict = MatchOptions {
        min_score: s1 + 1e-3,
        ..opts
    };
    assert!(
        match_predictions(&[p], &[&template], &corners, &distinct, &strict)
            .unwrap()
            .is_empty()
    );
}

#[test]
fn the_assignment_is_one_to_one_and_the_loser_gets_nothing() {
    // Both predictions see corner 0 as their best; the first scores higher there. The
    // second also has corner 1 in its ellipse, which passes its ratio test on its own
    // but is not given to it.
    let (t0, t1) = (patch(4, 0.0), patch(4, 0.05));
    let s = Matrix2::identity() * 16.0;
    let preds = [prediction(10, 30.0, 30.0, s), prediction(11, 34.0, 30.0, s)];
    let corners = [corner(32.0, 30.0), corner(38.0, 30.0)];
    let patches = [Some(patch(4, 0.0)), Some(patch(4, 0.7))];
    let opts = MatchOptions {
        min_score: 0.0,
        ..MatchOptions::default()
    };
    let m = match_predictions(&preds, &[&t0, &t1], &corners, &patches, &opts).unwrap();
    assert_eq!(
        m.iter()
            .map(|m| (m.prediction, m.corner))
            .collect::<Vec<_>>(),
        vec![(0, 0)]
    );
    assert!((m[0].score - 1.0).abs() < 1e-5);
    // The second prediction alone with corner 1 would take it.
    let alone = match_predictions(&preds[1..], &[&t1], &corners[1..], &patches[1..], &opts);
    assert_eq!(alone.unwrap().len(), 1);
    // Both predictions' proposals are real: the second alone with both corners takes 0.
    let m = match_predictions(&preds[1..], &[&t1], &corners, &patches, &opts).unwrap();
    assert_eq!(m[0].corner, 0);
}

#[test]
fn predictions_with_bad_covariances_are_skipped() {
    let template = patch(5, 0.0);
    let corners = [corner(10.0, 10.0)];
    let patches = [Some(template.clone())];
    let bad = [
        Matrix2::new(-1.0, 0.0, 0.0, 1.0),
        Matrix2::new(1.0, 2.0, 2.0, 1.0),
        Matrix2::zeros(),
        Matrix2::new(f64::NAN, 0.0, 0.0, 1.0),
        Matrix2::new(f64::INFINITY, 0.0, 0.0, 1.0),
        Matrix2::new(1e-320, 0.0, 0.0, 1e-320),
    ];
    for s in bad {
        let p = prediction(0, 10.0, 10.0, s);
        let m = match_predictions(
            &[p],
            &[&template],
            &corners,
            &patches,
            &MatchOptions::default(),
        );
        assert!(m.unwrap().is_empty(), "{s}");
    }
    let p = prediction(0, f64::NAN, 10.0, Matrix2::identity());
    let m = match_predictions(
        &[p],
        &[&template],
        &corners,
        &patches,
        &MatchOptions::default(),
    );
    assert!(m.unwrap().is_empty());
    // A corner at NaN is never a candidate either.
    let p = prediction(0, 10.0, 10.0, Matrix2::identity());
    let m = match_predictions(
        &[p],
        &[&template],
        &[corner(f64::NAN, 10.0)],
        &patches,
        &MatchOptions::default(),
    );
    assert!(m.unwrap().is_empty());
}

#[test]
fn inconsistent_inputs_are_refused_with_the_offending_value() {
    let t = patch(6, 0.0);
    let p = prediction(0, 0.0, 0.0, Matrix2::identity());
    let c = [corner(0.0, 0.0)];
    let opts = MatchOptions::default();
    let err = match_predictions(&[p, p], &[&t], &c, &[None], &opts).unwrap_err();
    assert!(matches!(
        err,
        VisionError::LengthMismatch {
            name: "templates",
            found: 1,
            expected: 2,
            ..
        }
    ));
    let err = match_predictions(&[p], &[&t], &c, &[], &opts).unwrap_err();
    assert!(matches!(
        err,
        VisionError::LengthMismatch {
            name: "patches",
            ..
        }
    ));
    let small = Patch::from_intensities(1, (0..9).map(|i| i as f32).collect()).unwrap();
    let err = match_predictions(&[p], &[&t], &c, &[Some(small)], &opts).unwrap_err();
    assert!(err.to_string().contains("corner 0"), "{err}");
    for (bad, name) in [
        (
            MatchOptions {
                chi2_gate: 0.0,
                ..opts
            },
            "matching.chi2_gate",
        ),
        (
            MatchOptions {
                min_score: 1.5,
                ..opts
            },
            "matching.min_score",
        ),
        (MatchOptions { ratio: 0.0, ..opts }, "matching.ratio"),
        (
            MatchOptions {
                max_search_px: f64::NAN,
                ..opts
            },
            "matching.max_search_px",
        ),
    ] {
        let err = match_predictions(&[p], &[&t], &c, &[None], &bad).unwrap_err();
        assert!(err.to_string().contains(name), "{err}");
    }
    // No predictions: nothing to do, whatever the corners.
    assert!(
        match_predictions(&[], &[], &c, &[None], &opts)
            .unwrap()
            .is_empty()
    );
}

/// Random predictions over random corners: every match lies inside its gate, scores at
/// least `min_score`, and no corner or prediction is used twice.
fn check_matches(preds: &[Prediction], corners: &[Corner], m: &[Match], opts: &MatchOptions) {
    let mut used_c = std::collections::HashSet::new();
    let mut used_p = std::collections::HashSet::new();
    for m in m {
        assert!(used_c.insert(m.corner) && used_p.insert(m.prediction));
        let p = &preds[m.prediction];
        let d = Vector2::new(corners[m.corner].x, corners[m.corner].y) - p.z;
        let d2 = (d.transpose() * p.s.try_inverse().unwrap() * d)[(0, 0)];
        assert!((d2 - m.mahalanobis2).abs() < 1e-9 * (1.0 + d2));
        assert!(d2 <= opts.chi2_gate && d.norm() <= opts.max_search_px);
        assert!(m.score >= opts.min_score);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn random_searches_respect_the_gate_and_one_to_one(seed in any::<u64>(), n in 1usize..40) {
        let mut rng = Rng(seed | 1);
        let kinds = 4; // few distinct appearances: many conflicts and ambiguities
        let corners: Vec<Corner> =
            (0..3 * n).map(|_| corner(rng.range(0.0, 200.0), rng.range(0.0, 150.0))).collect();
        let patches: Vec<Option<Patch>> = (0..3 * n)
            .map(|i| (i % 7 != 0).then(|| patch(i as u64 % kinds, rng.range(0.0, 0.5) as f32)))
            .collect();
        let templates: Vec<Patch> = (0..n).map(|i| patch(i as u64 % kinds, 0.0)).collect();
        let preds: Vec<Prediction> = (0..n)
            .map(|i| {
                let (a, b) = (rng.range(1.0, 400.0), rng.range(1.0, 400.0));
                let c = rng.range(-0.9, 0.9) * (a * b).sqrt();
                prediction(i as u64, rng.range(0.0, 200.0), rng.range(0.0, 150.0), Matrix2::new(a, c, c, b))
            })
            .collect();
        let refs: Vec<&Patch> = templates.iter().collect();
        let opts = MatchOptions { min_score: 0.5, ..MatchOptions::default() };
        let m = match_predictions(&preds, &refs, &corners, &patches, &opts).unwrap();
        check_matches(&preds, &corners, &m, &opts);
        prop_assert!(m.windows(2).all(|w| w[0].prediction < w[1].prediction));
    }
}
