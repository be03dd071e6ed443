//! Golden values of the map build: the SHA-256 of the postcard-encoded map (and of its figures'
//! `Debug` text) for small seeded builds of the Barolo scenario. A refactor that is meant to
//! leave behaviour unchanged must leave these unchanged, bit for bit; a change that is meant to
//! change the map updates them here, saying why in its commit.
//!
//! The map's value is what `sha256sum` gives for the bytes of `postcard::to_stdvec(&map)`. The
//! values were computed on x86-64 Linux (the machine CI runs on) before the pipeline was cut
//! into modules; they depend on the platform's `f64` transcendental functions (`sin_cos`, `exp`)
//! as the map itself does.

use vigna_domain::scenario::Scenario;
use vigna_mapping::{MapConfig, SimConfig, build_map, simulate_cloud};

/// The encoded map's SHA-256 and its figures' (`{:?}`) SHA-256, at a density (points/m²).
const GOLDEN: [(f64, &str, &str); 2] = [
    (
        15.0,
        "c5f0d1ab25cbe4f93e66997ff85f0b9124c6a9ff955a0016fb3fb2483dfb245b",
        "fbcb92cb87795b70cb3ad71dd4814202c8e07a77d6223ef19d2be4b105cb6beb",
    ),
    (
        50.0,
        "2f0f6237825d7e5c7f150fa13f554a0d932b0d51f4173f7b87e320f3a7e3f656",
        "7d0f24fd1187bf777d39930c29b4ff7f6dcc90bca70ee5b4466d11242eac31d0",
    ),
];

#[test]
fn the_encoded_map_of_a_seeded_build_is_pinned() {
    assert_eq!(
        sha256_hex(b"abc"),
        "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    );
    assert_eq!(
        sha256_hex(&[b'a'; 1000]),
        "41edece42d63e8d9bf515a9ba6932e1c20cbc9f5a5d134645adb5db1b9737ea3"
    );
    let scn = Scenario::barolo();
    let mut got = vec![];
    for (density, _, _) in GOLDEN {
        let sim = SimConfig {
            density_per_m2: density,
            ..SimConfig::default()
        };
        let cloud = simulate_cloud(&scn, &[], &sim).unwrap();
        let (map, fig) = build_map(&cloud, Some(&scn.boundary), &MapConfig::default()).unwrap();
        let bytes = postcard::to_stdvec(&map).unwrap();
        got.push((
            density,
            sha256_hex(&bytes),
            sha256_hex(format!("{fig:?}").as_bytes()),
        ));
    }
    let want: Vec<(f64, String, String)> = GOLDEN
        .iter()
        .map(|&(d, m, f)| (d, m.to_string(), f.to_string()))
        .collect();
    assert_eq!(got, want, "the map build's output changed");
}

/// SHA-256 (FIPS 180-4), as lowercase hex: a few lines here rather than a dependency for one
/// test.
fn sha256_hex(data: &[u8]) -> String {
    const K: [u32; 64] = [
        0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4,
        0xab1c5ed5, 0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe,
        0x9bdc06a7, 0xc19bf174, 0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f,
        0x4a7484aa, 0x5cb0a9dc, 0x76f988da, 0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7,
        0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967, 0x27b70a85, 0x2e1b2138, 0x4d2c6dfc,
        0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85, 0xa2bfe8a1, 0xa81a664b,
        0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070, 0x19a4c116,
        0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
        0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7,
        0xc67178f2,
    ];
    let mut h: [u32; 8] = [
        0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a, 0x510e527f, 0x9b05688c, 0x1f83d9ab,
        0x5be0cd19,
    ];
    let mut msg = data.to_vec();
    msg.push(0x80);
    while msg.len() % 64 != 56 {
        msg.push(0);
    }
    msg.extend_from_slice(&((data.len() as u64) * 8).to_be_bytes());
    for block in msg.chunks_exact(64) {
        let mut w = [0u32; 64];
        for (i, word) in block.chunks_exact(4).enumerate() {
            w[i] = u32::from_be_bytes([word[0], word[1], word[2], word[3]]);
        }
        for i in 16..64 {
            let s0 = w[i - 15].rotate_right(7) ^ w[i - 15].rotate_right(18) ^ (w[i - 15] >> 3);
            let s1 = w[i - 2].rotate_right(17) ^ w[i - 2].rotate_right(19) ^ (w[i - 2] >> 10);
            w[i] = w[i - 16]
                .wrapping_add(s0)
                .wrapping_add(w[i - 7])
                .wrapping_add(s1);
        }
        let mut v = h;
        for i in 0..64 {
            let [a, b, c, d, e, f, g, hh] = v;
            let s1 = e.rotate_right(6) ^ e.rotate_right(11) ^ e.rotate_right(25);
            let ch = (e & f) ^ (!e & g);
            let t1 = hh
                .wrapping_add(s1)
                .wrapping_add(ch)
                .wrapping_add(K[i])
                .wrapping_add(w[i]);
            let s0 = a.rotate_right(2) ^ a.rotate_right(13) ^ a.rotate_right(22);
            let maj = (a & b) ^ (a & c) ^ (b & c);
            let t2 = s0.wrapping_add(maj);
            v = [t1.wrapping_add(t2), a, b, c, d.wrapping_add(t1), e, f, g];
        }
        for (x, y) in h.iter_mut().zip(v) {
            *x = x.wrapping_add(y);
        }
    }
    h.iter().map(|x| format!("{x:08x}")).collect()
}
