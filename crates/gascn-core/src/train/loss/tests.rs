use super::*;
use crate::chamfer::tensor as ct;

fn cloud(b: i64, n: i64, seed: i64, kind: Kind) -> Tensor {
    (crate::model::init::test_tensor(&[b, n, 3], seed as u64, false) - 0.5).to_kind(kind)
}

#[test]
fn default_alpha_is_pcn_schedule_at_its_boundaries() {
    let s = AlphaSchedule::default();
    s.validate().unwrap();
    for (step, want) in [
        (0, 0.01),
        (9_999, 0.01),
        (10_000, 0.1),
        (19_999, 0.1),
        (20_000, 0.5),
        (49_999, 0.5),
        (50_000, 1.0),
        (u64::MAX, 1.0),
    ] {
        assert_eq!(s.alpha_at(step), want, "step {step}");
    }
    assert_eq!(LossConfig::default().alpha_at(10_000), 0.1);
    assert_eq!(LossConfig::default().form, LossForm::L1);
}

#[test]
fn constant_and_linear_schedules() {
    assert_eq!(AlphaSchedule::Constant(0.3).alpha_at(123_456), 0.3);
    let lin = AlphaSchedule::Linear {
        from: 0.0,
        to: 1.0,
        over_steps: 100,
    };
    assert_eq!(lin.alpha_at(0), 0.0);
    assert!((lin.alpha_at(25) - 0.25).abs() < 1e-15);
    assert_eq!(lin.alpha_at(100), 1.0);
    assert_eq!(lin.alpha_at(1_000), 1.0);
    let instant = AlphaSchedule::Linear {
        from: 0.0,
        to: 0.7,
        over_steps: 0,
    };
    assert_eq!(instant.alpha_at(0), 0.7);
}

#[test]
fn invalid_schedules_are_rejected_not_panics() {
    let bad = [
        AlphaSchedule::Constant(f64::NAN),
        AlphaSchedule::Constant(-1.0),
        AlphaSchedule::Steps {
            values: vec![],
            at_steps: vec![],
        },
        AlphaSchedule::Steps {
            values: vec![0.1, 0.2],
            at_steps: vec![0],
        },
        AlphaSchedule::Steps {
            values: vec![0.1, 0.2],
            at_steps: vec![5, 10],
        },
        AlphaSchedule::Steps {
            values: vec![0.1, 0.2],
            at_steps: vec![0, 0],
        },
        AlphaSchedule::Linear {
            from: 0.0,
            to: f64::INFINITY,
            over_steps: 3,
        },
    ];
    for s in bad {
        assert!(
            matches!(
                s.validate(),
                Err(Error::InvalidArgument { name: "alpha", .. })
            ),
            "{s:?}"
        );
        let _ = s.alpha_at(7); // defined, no panic
    }
    let x = cloud(1, 8, 0, Kind::Float);
    let config = LossConfig {
        alpha: AlphaSchedule::Constant(-1.0),
        ..LossConfig::default()
    };
    assert!(completion_loss(&x, &x, &x, &config, 0).is_err());
}

#[test]
fn serde_forms() {
    let c: LossConfig =
        serde_json::from_str(r#"{"form": "l2", "alpha": {"constant": 0.5}}"#).unwrap();
    assert_eq!(c.form, LossForm::L2);
    assert_eq!(c.alpha, AlphaSchedule::Constant(0.5));
    assert_eq!(c.search, NeighbourSearch::Auto);
    let d: LossConfig = serde_json::from_str("{}").unwrap();
    assert_eq!(d, LossConfig::default());
    let json = serde_json::to_string(&LossConfig::default()).unwrap();
    assert!(json.contains(r#""form":"l1""#), "{json}");
    assert!(
        json.contains(r#""steps":{"values":[0.01,0.1,0.5,1.0],"at_steps":[0,10000,20000,50000]}"#),
        "{json}"
    );
    let back: LossConfig = serde_json::from_str(&json).unwrap();
    assert_eq!(back, LossConfig::default());
    let lin: AlphaSchedule =
        serde_json::from_str(r#"{"linear": {"from": 0.1, "to": 1.0, "over_steps": 10}}"#).unwrap();
    assert!(matches!(lin, AlphaSchedule::Linear { over_steps: 10, .. }));
    let search: NeighbourSearch = serde_json::from_str(r#""kdtree""#).unwrap();
    assert_eq!(search, NeighbourSearch::KdTree);
}

#[test]
fn loss_equals_the_chamfer_definitions() {
    let gt = cloud(2, 70, 1, Kind::Double);
    let coarse = cloud(2, 20, 2, Kind::Double);
    let fine = cloud(2, 50, 3, Kind::Double);
    let step = 15_000;
    let l1 = completion_loss(&coarse, &fine, &gt, &LossConfig::default(), step).unwrap();
    assert_eq!(l1.alpha, 0.1);
    assert_eq!(l1.total.kind(), Kind::Double);
    assert_eq!(l1.total.dim(), 0);
    let want = ct::completion_loss(&coarse, &fine, &gt, 0.1)
        .unwrap()
        .double_value(&[]);
    assert!((l1.total.double_value(&[]) - want).abs() < 1e-12);
    let c = ct::chamfer_loss(&coarse, &gt)
        .unwrap()
        .mean(Kind::Double)
        .double_value(&[]);
    let f = ct::chamfer_loss(&fine, &gt)
        .unwrap()
        .mean(Kind::Double)
        .double_value(&[]);
    assert!((l1.coarse - c).abs() < 1e-12 && (l1.fine - f).abs() < 1e-12);

    let config = LossConfig {
        form: LossForm::L2,
        alpha: AlphaSchedule::Constant(0.5),
        search: NeighbourSearch::Brute,
    };
    let l2 = completion_loss(&coarse, &fine, &gt, &config, step).unwrap();
    let c2 = ct::cd_l2(&coarse, &gt)
        .unwrap()
        .mean(Kind::Double)
        .double_value(&[]);
    let f2 = ct::cd_l2(&fine, &gt)
        .unwrap()
        .mean(Kind::Double)
        .double_value(&[]);
    assert!((l2.coarse - c2).abs() < 1e-12 && (l2.fine - f2).abs() < 1e-12);
    assert!((l2.total.double_value(&[]) - (c2 + 0.5 * f2)).abs() < 1e-12);
}

#[test]
fn bf16_inputs_give_an_f32_loss_with_gradients() {
    let gt = cloud(2, 64, 4, Kind::BFloat16);
    let coarse = cloud(2, 16, 5, Kind::BFloat16).set_requires_grad(true);
    let fine = cloud(2, 64, 6, Kind::BFloat16).set_requires_grad(true);
    for form in [LossForm::L1, LossForm::L2] {
        let config = LossConfig {
            form,
            ..LossConfig::default()
        };
        let parts = completion_loss(&coarse, &fine, &gt, &config, 60_000).unwrap();
        assert_eq!(parts.total.kind(), Kind::Float);
        assert_eq!(parts.alpha, 1.0);
        // Same value as the f32 computation on the same (bf16-representable) points.
        let f32_parts = completion_loss(
            &coarse.to_kind(Kind::Float),
            &fine.to_kind(Kind::Float),
            &gt.to_kind(Kind::Float),
            &config,
            60_000,
        )
        .unwrap();
        assert!((parts.total.double_value(&[]) - f32_parts.total.double_value(&[])).abs() < 1e-6);
        parts.total.backward();
        let g = fine.grad();
        assert_eq!(g.kind(), Kind::BFloat16);
        assert!(g.abs().sum(Kind::Double).double_value(&[]) > 0.0);
        assert_eq!(g.isnan().any().int64_value(&[]), 0);
    }
}

#[test]
fn shape_errors() {
    let ok = cloud(2, 10, 7, Kind::Float);
    let config = LossConfig::default();
    let shape = |r: Result<LossParts>| matches!(r, Err(Error::Shape { .. }));
    assert!(shape(completion_loss(
        &ok.view([20, 3]),
        &ok,
        &ok,
        &config,
        0
    )));
    assert!(shape(completion_loss(
        &ok,
        &ok.view([2, 15, 2]),
        &ok,
        &config,
        0
    )));
    assert!(shape(completion_loss(
        &ok,
        &ok,
        &ok.narrow(0, 0, 1),
        &config,
        0
    )));
    assert!(shape(completion_loss(
        &ok,
        &ok,
        &ok.to_kind(Kind::Int64),
        &config,
        0
    )));
}

#[test]
fn schedules_parse_from_their_command_line_spelling() {
    let parse = |s: &str| s.parse::<AlphaSchedule>();
    assert_eq!(parse("0.25").unwrap(), AlphaSchedule::Constant(0.25));
    assert_eq!(parse("pcn").unwrap(), AlphaSchedule::default());
    // PCN's 10k/20k/50k of 300k, scaled to 6,000 steps.
    assert_eq!(
        parse("pcn:6000").unwrap(),
        AlphaSchedule::Steps {
            values: vec![0.01, 0.1, 0.5, 1.0],
            at_steps: vec![0, 200, 400, 1000],
        }
    );
    assert_eq!(
        parse("ramp:0.1:1:100").unwrap(),
        AlphaSchedule::Linear {
            from: 0.1,
            to: 1.0,
            over_steps: 100
        }
    );
    let steps = parse("steps:0.1@0,1@500").unwrap();
    assert_eq!(steps.alpha_at(499), 0.1);
    assert_eq!(steps.alpha_at(500), 1.0);
    for bad in [
        "",
        "-1",
        "nan",
        "pcn:10",
        "pcn:x",
        "ramp:1:2",
        "steps:1@5",
        "steps:1",
        "wave:1",
        "steps:1@0,2@0",
    ] {
        let err = parse(bad).unwrap_err().to_string();
        assert!(err.contains("alpha"), "{bad:?}: {err}");
    }
}
