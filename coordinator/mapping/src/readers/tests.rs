//! The readers on the shared sample files, bad files, and round trips.

use super::*;
use proptest::prelude::*;
use std::path::PathBuf;

fn data(f: &str) -> PathBuf {
    // Tests run from the crate directory; the shared data lives beside the workspace.
    let base = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/pointclouds");
    base.join(f)
}

fn tmp(name: &str, bytes: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vigna-mapping-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn reads_every_shared_file_with_its_point_count() {
    let las = read_cloud(&data("simple.las")).unwrap();
    assert_eq!(las.format, CloudFormat::Las);
    assert_eq!(las.declared_points, Some(1065));
    assert_eq!(las.cloud.len(), 1065);
    let laz = read_cloud(&data("simple.laz")).unwrap();
    assert_eq!(laz.format, CloudFormat::Laz);
    assert_eq!(laz.cloud.len(), 1065);
    assert_eq!(laz.cloud.world(10), las.cloud.world(10));
    let l14 = read_cloud(&data("test1_4.las")).unwrap();
    assert_eq!(l14.declared_points, Some(1000));
    assert_eq!(l14.cloud.len(), 1000);
    let xyz = read_cloud(&data("simple_las.xyz")).unwrap();
    let csv = read_cloud(&data("simple_las.csv")).unwrap();
    assert_eq!(xyz.cloud.len(), 1065);
    assert_eq!(csv.cloud.len(), 1065);
    // The text files are simple.las to 0.01 m.
    for i in [0usize, 500, 1064] {
        let (a, b, c) = (
            las.cloud.world(i).unwrap(),
            xyz.cloud.world(i).unwrap(),
            csv.cloud.world(i).unwrap(),
        );
        for k in 0..3 {
            assert!(
                (a[k] - b[k]).abs() <= 0.0051 && (a[k] - c[k]).abs() <= 0.0051,
                "{i} {a:?} {b:?} {c:?}"
            );
        }
    }
    let b = las.cloud.bounds();
    assert!(
        (b.min[0] - 635619.85).abs() < 0.01 && (b.max[2] - 586.38).abs() < 0.01,
        "{b:?}"
    );
    let t = read_cloud(&data("simple_text.ply")).unwrap();
    assert_eq!(t.format, CloudFormat::PlyAscii);
    assert_eq!(t.cloud.len(), 3);
    assert_eq!(t.cloud.world(1), Some([0.0, 1.0, 0.0]));
    let s = read_cloud(&data("sized_dims.ply")).unwrap();
    assert_eq!(s.cloud.len(), 1);
    assert_eq!(s.cloud.world(0), Some([1.0, 12346.0, 0.0]));
    assert_eq!(s.warnings.len(), 1);
    let e = read_cloud(&data("text_extradim.ply")).unwrap();
    assert_eq!(e.cloud.len(), 1);
    let p = e.cloud.world(0).unwrap();
    assert!(
        (p[0] + 2.64944).abs() < 1e-5
            && (p[1] + 13.0955).abs() < 1e-4
            && (p[2] - 0.00640115).abs() < 1e-6,
        "{p:?}"
    );
}

#[test]
fn bad_files_are_one_line_errors_naming_the_file() {
    let las = std::fs::read(data("simple.las")).unwrap();
    let e = read_cloud(&tmp("cut.las", &las[..20_000])).unwrap_err();
    assert!(
        e.to_string().contains("cut.las") && e.to_string().contains("truncated"),
        "{e}"
    );
    let laz = std::fs::read(data("simple.laz")).unwrap();
    let e = read_cloud(&tmp("cut.laz", &laz[..9_000])).unwrap_err();
    assert!(e.to_string().contains("cut.laz"), "{e}");
    // A header that claims 100 million points in a 36 kB file.
    let mut big = las.clone();
    big[107..111].copy_from_slice(&100_000_000u32.to_le_bytes());
    let e = read_cloud(&tmp("liar.las", &big)).unwrap_err();
    assert!(
        e.to_string().contains("liar.las") && e.to_string().contains("100000000"),
        "{e}"
    );
    let e = read_cloud(&tmp("las.ply", &las)).unwrap_err();
    assert!(
        matches!(
            e.problem,
            ReadProblem::Mislabelled {
                label: "PLY",
                found: "LAS/LAZ"
            }
        ),
        "{e}"
    );
    let e = read_cloud(&tmp("text.las", b"1 2 3\n")).unwrap_err();
    assert!(matches!(e.problem, ReadProblem::Mislabelled { .. }), "{e}");
    let e = read_cloud(&tmp("empty.xyz", b"")).unwrap_err();
    assert_eq!(e.problem, ReadProblem::Empty);
    let e = read_cloud(&tmp("hdr.csv", b"x,y,z\n")).unwrap_err();
    assert_eq!(e.problem, ReadProblem::Empty);
    let e = read_cloud(&tmp("nan.xyz", b"1 2 3\n4 nan 6\n")).unwrap_err();
    assert_eq!(e.problem, ReadProblem::NonFinite { index: 1 });
    let e = read_cloud(&tmp("inf.csv", b"x,y,z\n1,2,inf\n")).unwrap_err();
    assert_eq!(e.problem, ReadProblem::NonFinite { index: 0 });
    let e = read_cloud(&tmp("short.xyz", b"1 2 3\n4 5\n")).unwrap_err();
    assert!(
        matches!(e.problem, ReadProblem::Parse { line: 2, .. }),
        "{e}"
    );
    let e = read_cloud(&tmp("two.xyz", b"1 2\n3 4\n")).unwrap_err();
    assert!(
        matches!(e.problem, ReadProblem::Parse { line: 1, .. }),
        "{e}"
    );
    let e = read_cloud(&tmp("word.xyz", b"1 2 3\n4 five 6\n")).unwrap_err();
    assert!(
        matches!(e.problem, ReadProblem::Parse { line: 2, .. }),
        "{e}"
    );
    let e = read_cloud(&tmp("cloud.bin", b"1 2 3\n")).unwrap_err();
    assert!(matches!(e.problem, ReadProblem::UnknownFormat(_)), "{e}");
    let ply = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 5 6\n";
    let e = read_cloud(&tmp("cut.ply", ply)).unwrap_err();
    assert_eq!(
        e.problem,
        ReadProblem::Truncated {
            expected: 3,
            got: 2
        }
    );
    let e = read_cloud(&tmp(
        "nohdr.ply",
        b"ply\nformat ascii 1.0\nelement vertex 1\n",
    ))
    .unwrap_err();
    assert!(matches!(e.problem, ReadProblem::BadHeader { .. }), "{e}");
    let e = read_cloud(&tmp(
        "nox.ply",
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float y\nend_header\n1\n",
    ))
    .unwrap_err();
    assert_eq!(e.problem, ReadProblem::NoCoordinate("x"));
    let e = read_cloud(&tmp("none.ply", b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nend_header\n")).unwrap_err();
    assert_eq!(e.problem, ReadProblem::Empty);
    let mut bin = b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
    bin.extend_from_slice(&[0u8; 12 + 5]);
    let e = read_cloud(&tmp("cutbin.ply", &bin)).unwrap_err();
    assert_eq!(
        e.problem,
        ReadProblem::Truncated {
            expected: 2,
            got: 1
        }
    );
    assert!(!e.to_string().contains('\n'));
    let e = read_cloud(Path::new("/nonexistent/x.ply")).unwrap_err();
    assert!(matches!(e.problem, ReadProblem::Io(_)));
}

fn ply_binary(points: &[[f64; 3]], big: bool) -> Vec<u8> {
    let mut v = format!(
        "ply\nformat {} 1.0\ncomment made by a test\nelement face 1\nproperty list uchar int vertex_indices\nelement vertex {}\nproperty double x\nproperty uchar red\nproperty float y\nproperty list uchar uint16 junk\nproperty double z\nend_header\n",
        if big { "binary_big_endian" } else { "binary_little_endian" },
        points.len()
    )
    .into_bytes();
    let i32b = |x: i32| {
        if big {
            x.to_be_bytes()
        } else {
            x.to_le_bytes()
        }
    };
    v.push(3);
    for k in 0..3 {
        v.extend_from_slice(&i32b(k));
    }
    for p in points {
        v.extend_from_slice(&if big {
            p[0].to_be_bytes()
        } else {
            p[0].to_le_bytes()
        });
        v.push(7);
        let y = p[1] as f32;
        v.extend_from_slice(&if big {
            y.to_be_bytes()
        } else {
            y.to_le_bytes()
        });
        v.push(2);
        v.extend_from_slice(&[1, 2, 3, 4]);
        v.extend_from_slice(&if big {
            p[2].to_be_bytes()
        } else {
            p[2].to_le_bytes()
        });
    }
    v
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn binary_and_text_round_trip(pts in proptest::collection::vec(prop::array::uniform3(-1000.0f64..1000.0), 1..200), big in any::<bool>()) {
        let o = read_ply(io::Cursor::new(ply_binary(&pts, big)), "mem.ply").unwrap();
        prop_assert_eq!(o.cloud.len(), pts.len());
        let text: String = pts.iter().map(|p| format!("{};{};{}\n", p[0], p[1], p[2])).collect();
        let t = read_text(io::Cursor::new(format!("X;Y;Z\n{text}")), "mem.csv").unwrap();
        for (i, p) in pts.iter().enumerate() {
            let a = o.cloud.world(i).unwrap();
            let b = t.cloud.world(i).unwrap();
            for k in 0..3 {
                // f32 local coordinates within about 1 km of the offset, and y stored as f32.
                prop_assert!((a[k] - p[k]).abs() < 1e-3, "{:?} {:?}", a, p);
                prop_assert!((b[k] - p[k]).abs() < 1e-3);
            }
        }
    }
}
