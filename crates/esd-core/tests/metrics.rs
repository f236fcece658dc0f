//! The paper's metrics on hand-computed cases: trajectory errors, resampling, confidence errors,
//! aggregates and worst frames.

use esd_core::annotation::PointPx;
use esd_core::ground_truth::ConfidenceMap;
use esd_core::metrics::{
    self, ConfidenceErrors, FrameRecord, Metric, MetricsError, Summary, TrajectoryErrors,
    TrajectoryMetrics, confidence_errors, resample_by_arc_length, summarize, trajectory_errors,
    trajectory_metrics, worst_k,
};

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-9
}

fn assert_points(got: &[PointPx], want: &[PointPx]) {
    assert_eq!(got.len(), want.len(), "{got:?} vs {want:?}");
    for (g, w) in got.iter().zip(want) {
        assert!(
            close(g[0], w[0]) && close(g[1], w[1]),
            "{got:?} vs {want:?}"
        );
    }
}

// ---------------------------------------------------------------- trajectories

#[test]
fn shifted_line_has_ade_fde_frechet_5() {
    let gt: Vec<PointPx> = (0..6).map(|i| [10.0 * f64::from(i), 2.0]).collect();
    let pred: Vec<PointPx> = gt.iter().map(|p| [p[0] + 3.0, p[1] + 4.0]).collect();
    let e = trajectory_errors(&pred, &gt).unwrap();
    assert!(
        close(e.ade, 5.0) && close(e.fde, 5.0) && close(e.frechet, 5.0),
        "{e:?}"
    );
}

#[test]
fn three_point_frechet_is_the_best_monotone_coupling() {
    // P = (0,0) (1,0) (2,0), Q = (0,1) (1,2) (2,1): every coupling pairs Q1 with some P, the
    // nearest being P1 at distance 2, so FD = 2; ADE = (1 + 2 + 1) / 3, FDE = 1.
    let p = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]];
    let q = [[0.0, 1.0], [1.0, 2.0], [2.0, 1.0]];
    let e = trajectory_errors(&p, &q).unwrap();
    assert!(close(e.frechet, 2.0), "{e:?}");
    assert!(close(e.ade, 4.0 / 3.0) && close(e.fde, 1.0), "{e:?}");

    // P = (0,0) (2,0) (2,0), Q = (0,0) (0,0) (2,0): point by point the middle pair is 2 apart,
    // but the coupling (P0,Q0) (P0,Q1) (P1,Q2) (P2,Q2) has every pair at 0: FD = 0.
    let p = [[0.0, 0.0], [2.0, 0.0], [2.0, 0.0]];
    let q = [[0.0, 0.0], [0.0, 0.0], [2.0, 0.0]];
    let e = trajectory_errors(&p, &q).unwrap();
    assert!(close(e.frechet, 0.0), "{e:?}");
    assert!(close(e.ade, 2.0 / 3.0) && close(e.fde, 0.0), "{e:?}");
}

#[test]
fn trajectory_errors_guard_their_inputs() {
    assert_eq!(
        trajectory_errors(&[], &[]),
        Err(MetricsError::EmptyPrediction)
    );
    assert_eq!(
        trajectory_errors(&[[0.0, 0.0]], &[[0.0, 0.0], [1.0, 1.0]]),
        Err(MetricsError::PointCountMismatch {
            predicted: 1,
            ground_truth: 2
        })
    );
    let e = trajectory_errors(&[[f64::NAN, 0.0]], &[[0.0, 0.0]]).unwrap();
    assert!(e.ade.is_nan() && e.fde.is_nan() && e.frechet.is_nan());
}

#[test]
fn resampling_an_l_keeps_ends_and_equal_arc_spacing() {
    let l = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]];
    // length 20, 6 points: every 4 along the path, round the corner
    let r = resample_by_arc_length(&l, 6);
    assert_points(
        &r,
        &[
            [0.0, 0.0],
            [4.0, 0.0],
            [8.0, 0.0],
            [10.0, 2.0],
            [10.0, 6.0],
            [10.0, 10.0],
        ],
    );
    // arc position of each point: x on the first leg, 10 + y on the second
    let arc: Vec<f64> = r
        .iter()
        .map(|p| if p[1] == 0.0 { p[0] } else { 10.0 + p[1] })
        .collect();
    for w in arc.windows(2) {
        assert!(close(w[1] - w[0], 4.0), "{arc:?}");
    }
    assert_points(
        &resample_by_arc_length(&l, 5),
        &[
            [0.0, 0.0],
            [5.0, 0.0],
            [10.0, 0.0],
            [10.0, 5.0],
            [10.0, 10.0],
        ],
    );
    // the exact vertex count is kept where it lands on vertices; more points than vertices
    assert_eq!(resample_by_arc_length(&l, 3), l.to_vec());
    assert_eq!(resample_by_arc_length(&l, 40).len(), 40);
}

#[test]
fn resampling_guards_degenerate_input() {
    assert!(resample_by_arc_length(&[], 6).is_empty());
    assert!(resample_by_arc_length(&[[1.0, 2.0], [3.0, 4.0]], 0).is_empty());
    assert_eq!(
        resample_by_arc_length(&[[1.0, 2.0]], 3),
        vec![[1.0, 2.0]; 3]
    );
    assert_eq!(
        resample_by_arc_length(&[[1.0, 2.0], [1.0, 2.0], [1.0, 2.0]], 4),
        vec![[1.0, 2.0]; 4]
    );
    assert_eq!(
        resample_by_arc_length(&[[1.0, 2.0], [5.0, 2.0]], 1),
        vec![[1.0, 2.0]]
    );
    // non-finite vertices are dropped; repeated vertices do no harm
    assert_points(
        &resample_by_arc_length(
            &[
                [0.0, 0.0],
                [f64::NAN, 3.0],
                [5.0, 0.0],
                [5.0, 0.0],
                [10.0, 0.0],
            ],
            3,
        ),
        &[[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]],
    );
}

#[test]
fn the_closest_ground_truth_is_chosen() {
    let pred: Vec<PointPx> = (0..6).map(|i| [10.0 * f64::from(i), 50.0]).collect();
    let far = vec![[0.0, 200.0], [50.0, 200.0]];
    let near = vec![[0.0, 52.0], [50.0, 52.0]];
    let empty: Vec<PointPx> = vec![[f64::NAN, f64::NAN]];
    let m = trajectory_metrics(&pred, &[empty, far.clone(), near, far], 400, 300).unwrap();
    assert_eq!(m.gt_index, 2);
    assert!(close(m.image_px.ade, 2.0) && close(m.image_px.fde, 2.0));
    assert_eq!(m.gt_points.len(), 6);
    assert_points(&m.gt_points[..2], &[[0.0, 52.0], [10.0, 52.0]]);

    assert_eq!(
        trajectory_metrics(&pred, &[], 400, 300),
        Err(MetricsError::NoGroundTruth)
    );
    assert_eq!(
        trajectory_metrics(&[], &[vec![[0.0, 0.0]]], 400, 300),
        Err(MetricsError::EmptyPrediction)
    );
    assert_eq!(
        trajectory_metrics(&pred, &[vec![[0.0, 0.0]]], 0, 300),
        Err(MetricsError::EmptyFrame {
            width: 0,
            height: 300
        })
    );
}

#[test]
fn errors_in_the_128_frame_scale_x_and_y_separately() {
    // a 1280 x 640 image: x scales by 0.1, y by 0.2
    let gt = vec![[100.0, 100.0], [600.0, 100.0]];
    let along_x: Vec<PointPx> = resample_by_arc_length(&gt, 6)
        .iter()
        .map(|p| [p[0] + 10.0, p[1]])
        .collect();
    let m = trajectory_metrics(&along_x, std::slice::from_ref(&gt), 1280, 640).unwrap();
    assert!(close(m.image_px.ade, 10.0), "{m:?}");
    assert!(close(m.model_128.ade, 1.0) && close(m.model_128.fde, 1.0));
    assert!(close(m.model_128.frechet, 1.0));
    let along_y: Vec<PointPx> = resample_by_arc_length(&gt, 6)
        .iter()
        .map(|p| [p[0], p[1] + 10.0])
        .collect();
    let m = trajectory_metrics(&along_y, &[gt], 1280, 640).unwrap();
    assert!(close(m.image_px.ade, 10.0));
    assert!(close(m.model_128.ade, 2.0) && close(m.model_128.frechet, 2.0));
    // mapping model-input points to image pixels
    assert_eq!(
        metrics::scale_points(&[[64.0, 32.0]], 10.0, 5.0),
        vec![[640.0, 160.0]]
    );
}

// ---------------------------------------------------------------- confidence maps

fn gt_map(width: u32, height: u32, values: Vec<f32>) -> ConfidenceMap {
    ConfidenceMap {
        width,
        height,
        values,
    }
}

#[test]
fn mae_and_mse_of_small_maps_use_the_raw_prediction() {
    // GT 0, 1, 0.5, 1 is 0, 255, 127.5, 255 on the 0..255 scale; the raw prediction 300 is not
    // clamped to 255: errors 0, 0, -27.5, 45
    let gt = gt_map(2, 2, vec![0.0, 1.0, 0.5, 1.0]);
    let pred = [0.0, 255.0, 100.0, 300.0];
    let e = confidence_errors(&pred, 2, 2, 255.0, &gt).unwrap();
    assert!(close(e.mae, 72.5 / 4.0), "{e:?}");
    assert!(close(e.mse, (27.5 * 27.5 + 45.0 * 45.0) / 4.0), "{e:?}");

    // nor is a negative value raised to 0: errors -10, 0, 0, 0
    let pred = [-10.0, 255.0, 127.5, 255.0];
    let e = confidence_errors(&pred, 2, 2, 255.0, &gt).unwrap();
    assert!(close(e.mae, 2.5) && close(e.mse, 25.0), "{e:?}");
}

/// Defect: MAE/MSE/IoU compared a model's raw output with 255·GT whatever its card's `scale`, so
/// a model regressing 0..1 was scored as if it predicted almost nothing.
#[test]
fn a_model_on_the_unit_scale_is_scored_on_the_0_255_scale() {
    let gt = gt_map(2, 2, vec![0.0, 1.0, 0.5, 1.0]);
    let on_255 = [0.0, 255.0, 100.0, 300.0];
    let on_unit: Vec<f32> = on_255.iter().map(|v| v / 255.0).collect();
    let a = confidence_errors(&on_255, 2, 2, 255.0, &gt).unwrap();
    let b = confidence_errors(&on_unit, 2, 2, 1.0, &gt).unwrap();
    // The same up to the float32 rounding of the 0..1 values.
    let near = |x: f64, y: f64| (x - y).abs() <= 1e-6 * x.abs();
    assert!(near(a.mae, b.mae) && near(a.mse, b.mse), "{a:?} vs {b:?}");
    assert_eq!(a.iou, b.iou);
    assert!(near(b.mae, 72.5 / 4.0), "{b:?}");
    assert!(confidence_errors(&on_255, 2, 2, 0.0, &gt).is_err());
}

#[test]
fn margin_iou_of_known_maps() {
    // prediction mask (> 127.5): 1 0 1 0; GT mask (> 0.5): 1 1 0 0 -> 1 / 3
    let gt = gt_map(4, 1, vec![1.0, 0.8, 0.5, 0.0]);
    let e = confidence_errors(&[200.0, 0.0, 200.0, 127.5], 4, 1, 255.0, &gt).unwrap();
    assert!(close(e.iou, 1.0 / 3.0), "{e:?}");
    // identical masks
    let e = confidence_errors(&[255.0, 128.0, 0.0, 0.0], 4, 1, 255.0, &gt).unwrap();
    assert!(close(e.iou, 1.0), "{e:?}");
    // disjoint masks
    let e = confidence_errors(&[0.0, 0.0, 255.0, 255.0], 4, 1, 255.0, &gt).unwrap();
    assert!(close(e.iou, 0.0), "{e:?}");
    // both empty: defined as 1
    let empty = gt_map(2, 1, vec![0.0, 0.3]);
    let e = confidence_errors(&[0.0, 100.0], 2, 1, 255.0, &empty).unwrap();
    assert!(close(e.iou, 1.0), "{e:?}");
}

#[test]
fn confidence_errors_check_dimensions() {
    let gt = gt_map(2, 2, vec![0.0; 4]);
    assert_eq!(
        confidence_errors(&[0.0; 6], 3, 2, 255.0, &gt),
        Err(MetricsError::DimensionMismatch {
            pred_width: 3,
            pred_height: 2,
            gt_width: 2,
            gt_height: 2
        })
    );
    assert!(matches!(
        confidence_errors(&[0.0; 3], 2, 2, 255.0, &gt),
        Err(MetricsError::BadLength { len: 3, .. })
    ));
    assert!(matches!(
        confidence_errors(&[0.0; 4], 2, 2, 255.0, &gt_map(2, 2, vec![0.0; 3])),
        Err(MetricsError::BadLength {
            what: "ground truth",
            ..
        })
    ));
    assert!(matches!(
        confidence_errors(&[], 0, 0, 255.0, &gt_map(0, 0, vec![])),
        Err(MetricsError::EmptyFrame { .. })
    ));
    let e = confidence_errors(&[0.0, f32::NAN, 0.0, 0.0], 2, 2, 255.0, &gt).unwrap();
    assert!(e.mae.is_nan() && e.mse.is_nan() && e.iou.is_nan());
}

// ---------------------------------------------------------------- aggregates

#[test]
fn summary_of_a_known_list_skips_and_counts_nan() {
    let s = Summary::from_values([4.0, f64::NAN, 1.0, 3.0, 2.0, f64::INFINITY]);
    assert_eq!((s.count, s.skipped), (4, 2));
    assert_eq!(s.mean, Some(2.5));
    assert_eq!(s.median, Some(2.5));
    // rank 0.9 * 3 = 2.7 between 3 and 4
    assert!(close(s.p90.unwrap(), 3.7), "{s:?}");
    assert_eq!(s.max, Some(4.0));

    let s = Summary::from_values((1..=10).map(f64::from));
    assert_eq!(s.median, Some(5.5));
    assert!(close(s.p90.unwrap(), 9.1));
    let s = Summary::from_values([7.0]);
    assert_eq!((s.median, s.p90, s.max), (Some(7.0), Some(7.0), Some(7.0)));

    let s = Summary::from_values([f64::NAN]);
    assert_eq!((s.count, s.skipped), (0, 1));
    assert_eq!((s.mean, s.median, s.p90, s.max), (None, None, None, None));
}

fn record(frame: u64, clip: &str, mae: f64, ade: Option<f64>) -> FrameRecord {
    let errs = |v: f64| TrajectoryErrors {
        ade: v,
        fde: 2.0 * v,
        frechet: v,
    };
    FrameRecord {
        frame,
        clip: Some(clip.to_string()),
        trajectory: ade.map(|v| TrajectoryMetrics {
            image_px: errs(v),
            model_128: errs(v / 10.0),
            gt_index: 0,
            gt_points: vec![],
        }),
        confidence: Some(ConfidenceErrors {
            mae,
            mse: mae * mae,
            iou: 1.0 - mae / 100.0,
        }),
        tip_confidence: None,
    }
}

#[test]
fn worst_k_orders_by_the_metric_then_frame() {
    let recs = vec![
        record(0, "a", 5.0, None),
        record(1, "a", 9.0, None),
        record(2, "b", 9.0, None),
        record(3, "b", 1.0, None),
        record(4, "b", f64::NAN, None),
    ];
    let w = worst_k(&recs, Metric::Mae, 3);
    let frames: Vec<u64> = w.iter().map(|f| f.frame).collect();
    assert_eq!(frames, vec![1, 2, 0]);
    assert_eq!(w[0].value, 9.0);
    assert_eq!(w[1].clip.as_deref(), Some("b"));
    // IoU: worst is lowest (1 - mae/100: frames 1 and 2 lowest)
    let w = worst_k(&recs, Metric::Iou, 2);
    assert_eq!(w.iter().map(|f| f.frame).collect::<Vec<_>>(), vec![1, 2]);
    // more than there are: only the finite ones
    assert_eq!(worst_k(&recs, Metric::Mae, 10).len(), 4);
    // a metric no frame has
    assert!(worst_k(&recs, Metric::Ade, 3).is_empty());
}

#[test]
fn per_clip_and_per_run_aggregates() {
    let recs = vec![
        record(0, "b", 2.0, Some(4.0)),
        record(1, "a", 4.0, None),
        record(2, "b", f64::NAN, Some(f64::NAN)),
        record(3, "b", 6.0, Some(8.0)),
    ];
    let s = summarize(&recs, Metric::Mse, 2);
    assert_eq!(s.frames, 4);
    let mae = s.metrics[&Metric::Mae];
    assert_eq!((mae.count, mae.skipped), (3, 1));
    assert_eq!(mae.mean, Some(4.0));
    assert_eq!(mae.max, Some(6.0));
    let ade = s.metrics[&Metric::Ade];
    assert_eq!((ade.count, ade.skipped), (2, 1));
    assert_eq!(ade.median, Some(6.0));
    assert!(close(s.metrics[&Metric::Ade128].mean.unwrap(), 0.6));
    assert_eq!(s.metrics[&Metric::Fde].max, Some(16.0));

    // clips in order of first appearance
    let names: Vec<&str> = s.clips.iter().map(|c| c.clip.as_deref().unwrap()).collect();
    assert_eq!(names, vec!["b", "a"]);
    assert_eq!(s.clips[0].frames, 3);
    assert_eq!(s.clips[0].metrics[&Metric::Mae].mean, Some(4.0));
    assert_eq!(s.clips[0].metrics[&Metric::Mae].skipped, 1);
    assert_eq!(s.clips[1].metrics[&Metric::Mae].mean, Some(4.0));
    assert!(!s.clips[1].metrics.contains_key(&Metric::Ade));

    assert_eq!(s.worst_by, Metric::Mse);
    assert_eq!(
        s.worst.iter().map(|w| w.frame).collect::<Vec<_>>(),
        vec![3, 1]
    );

    // serialisable, metric names as keys
    let json = serde_json::to_string(&s).unwrap();
    assert!(json.contains("\"ade_128\""), "{json}");
    let back: metrics::RunSummary = serde_json::from_str(&json).unwrap();
    assert_eq!(back.clips.len(), 2);
    assert_eq!(back.metrics[&Metric::Mae], mae);
}

#[test]
fn metric_names_round_trip() {
    for m in Metric::all() {
        assert_eq!(m.name().parse::<Metric>(), Ok(m));
        assert_eq!(
            serde_json::to_string(&m).unwrap(),
            format!("\"{}\"", m.name())
        );
    }
    assert!("bogus".parse::<Metric>().is_err());
    assert!(!Metric::Iou.higher_is_worse() && Metric::Frechet.higher_is_worse());
}
