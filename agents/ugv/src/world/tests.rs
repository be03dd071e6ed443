use super::*;

fn square(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<[f64; 2]> {
    vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
}

#[test]
fn disc_and_rect_collisions() {
    let w = PlanningWorld::new(
        &[square(0.0, 0.0, 1.0, 1.0)],
        &[[[5.0, -5.0], [5.0, 5.0]]],
        &[],
    )
    .expect("world");
    let d = Footprint::Disc(0.5);
    assert!(w.collides(&d, Pose2::new(1.4, 0.5, 0.0)));
    assert!(!w.collides(&d, Pose2::new(1.6, 0.5, 0.0)));
    assert!(w.collides(&d, Pose2::new(4.6, 0.0, 0.0)));
    assert!(!w.collides(&d, Pose2::new(4.4, 0.0, 0.0)));
    let r = Footprint::ugv_body();
    // 0.75 half length along x reaches 1.0 from x = 1.7: gap 0.05
    assert!(!w.collides(&r, Pose2::new(1.8, 0.5, 0.0)));
    assert!(w.collides(&r, Pose2::new(1.7, 0.5, 0.0)));
    // rotated by 90°: half width 0.5 along x
    assert!(!w.collides(&r, Pose2::new(1.55, 0.5, std::f64::consts::FRAC_PI_2)));
    assert!(w.collides(&r, Pose2::new(1.45, 0.5, std::f64::consts::FRAC_PI_2)));
    assert!((w.clearance([3.0, 0.5], 10.0) - 2.0).abs() < 1e-5);
    assert!(w.collides(&d, Pose2::new(f64::NAN, 0.0, 0.0)));
    // swept disc: passes 0.6 m above the square, not 0.4 m
    assert!(w.swept_disc_free(0.5, [-2.0, 1.6], [3.0, 1.6]));
    assert!(!w.swept_disc_free(0.5, [-2.0, 1.4], [3.0, 1.4]));
    assert!(!w.swept_disc_free(0.5, [-2.0, -3.0], [3.0, 4.0]));
    assert_eq!(
        w.swept_disc_free(0.5, [2.0, 3.0], [4.0, -3.0]),
        w.segment_free(0.5, [2.0, 3.0], [4.0, -3.0], 0.01)
    );
}

#[test]
fn the_f64_pre_test_agrees_with_parry() {
    // a convex quadrilateral, a thin row and a segment; rectangles at random poses around them
    let w = PlanningWorld::new(
        &[
            vec![[0.0, 0.0], [2.0, 0.3], [1.7, 1.9], [0.2, 1.2]],
            square(4.0, -0.3, 14.0, 0.3),
        ],
        &[[[-3.0, -3.0], [1.0, -2.0]]],
        &[],
    )
    .expect("world");
    let cub = Cuboid::new(Vector::new(0.75, 0.5));
    let ident = Isometry::identity();
    let mut disagree = 0;
    let mut hits = 0;
    for k in 0..20_000 {
        let f = k as f64;
        let pose = Pose2::new(
            -4.0 + 18.0 * (0.5 + 0.5 * (0.731 * f).sin()),
            -4.0 + 6.5 * (0.5 + 0.5 * (1.177 * f).cos()),
            3.0 * (0.377 * f).sin(),
        );
        let ours = w.collides(&Footprint::ugv_body(), pose);
        let parry = w
            .shapes
            .iter()
            .any(|s| query::intersection_test(&iso(pose), &cub, &ident, s.shape()).unwrap_or(true));
        hits += usize::from(parry);
        disagree += usize::from(ours != parry);
    }
    assert!(hits > 2000, "{hits}");
    assert_eq!(disagree, 0);
}

proptest::proptest! {
    #[test]
    fn swept_check_is_never_weaker_than_sampling(
        ax in -3.0f64..8.0, ay in -3.0f64..8.0, bx in -3.0f64..8.0, by in -3.0f64..8.0, r in 0.05f64..0.8
    ) {
        let w = PlanningWorld::new(
            &[square(1.0, 1.0, 2.0, 4.0), vec![[4.0, 0.0], [6.0, 1.0], [5.0, 3.0]]],
            &[[[0.0, 6.0], [6.0, 6.5]]],
            &[],
        ).expect("world");
        if w.swept_disc_free(r, [ax, ay], [bx, by]) {
            proptest::prop_assert!(w.segment_free(r, [ax, ay], [bx, by], 0.01));
        }
        if !w.segment_free(r, [ax, ay], [bx, by], 0.01) {
            proptest::prop_assert!(!w.swept_disc_free(r, [ax, ay], [bx, by]));
        }
    }
}

#[test]
fn bisection_order_visits_every_sample() {
    // a wall thinner than the sample spacing is missed by sampling exactly as in index order
    let w = PlanningWorld::new(&[], &[[[5.03, -1.0], [5.03, 1.0]]], &[]).expect("world");
    assert!(w.segment_free(0.0, [0.0, 0.0], [10.0, 0.0], 0.1));
    assert!(!w.segment_free(0.05, [0.0, 0.0], [10.0, 0.0], 0.1));
    // 37 intervals; a wall that only sample k touches must be found for every k
    for k in 1..37usize {
        let x = 0.1 * k as f64 + 0.04;
        let w = PlanningWorld::new(&[], &[[[x, -1.0], [x, 1.0]]], &[]).expect("world");
        assert!(
            !w.segment_free(0.045, [0.0, 0.0], [3.7, 0.0], 0.1),
            "sample {k} missed"
        );
        assert!(w.segment_free(0.035, [0.0, 0.0], [3.7, 0.0], 0.1));
    }
}

#[test]
fn nonconvex_polygon_inside_is_collision() {
    // an L shape
    let l = vec![
        [0.0, 0.0],
        [4.0, 0.0],
        [4.0, 1.0],
        [1.0, 1.0],
        [1.0, 4.0],
        [0.0, 4.0],
    ];
    let w = PlanningWorld::new(&[l], &[], &[]).expect("world");
    assert!(w.collides(&Footprint::Disc(0.1), Pose2::new(0.5, 2.0, 0.0)));
    assert!(!w.collides(&Footprint::Disc(0.1), Pose2::new(2.5, 2.5, 0.0)));
    assert!(w.collides(&Footprint::ugv_body(), Pose2::new(2.0, 1.4, 0.0)));
}

#[test]
fn a_sliver_parry_finds_flat_is_kept_as_an_outline() {
    // convex, with an area, but flatter than parry's tolerance for a convex polygon
    let sliver = vec![[0.0, 0.0], [10.0, 0.0], [5.0, 1e-7]];
    assert!(ConvexPolygon::from_convex_polyline(sliver.iter().map(|p| pt(*p)).collect()).is_none());
    let w = PlanningWorld::new(&[sliver], &[], &[]).expect("world");
    assert!(w.collides(&Footprint::Disc(0.1), Pose2::new(5.0, 0.05, 0.0)));
    assert!(!w.collides(&Footprint::Disc(0.1), Pose2::new(5.0, 1.0, 0.0)));
}

#[test]
fn bad_input_is_an_error() {
    assert_eq!(
        PlanningWorld::new(&[vec![[0.0, 0.0], [1.0, 1.0]]], &[], &[]).err(),
        Some(WorldError::BadPolygon(0))
    );
    assert_eq!(
        PlanningWorld::new(&[], &[[[0.0, 0.0], [0.0, 0.0]]], &[]).err(),
        Some(WorldError::BadSegment(0))
    );
    assert_eq!(
        PlanningWorld::new(&[], &[], &[]).err(),
        Some(WorldError::Empty)
    );
}

#[test]
fn turning_area_containment() {
    let w = PlanningWorld::new(&[], &[], &[square(0.0, 0.0, 6.0, 10.0)]).expect("world");
    let fp = Footprint::ugv_body();
    assert_eq!(w.turning_area_at([3.0, 3.0]), Some(0));
    assert!(w.footprint_inside_area(&fp, Pose2::new(3.0, 3.0, 0.3), 0));
    assert!(!w.footprint_inside_area(&fp, Pose2::new(5.5, 3.0, 0.0), 0));
}
