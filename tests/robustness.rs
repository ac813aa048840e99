//! Property tests of the input boundaries (issue 6): whatever text or numbers arrive, the scene
//! parser and the C ABI answer with a value or an error — never a panic, never a crash.
//! A deterministic generator (fixed seed) keeps the cases reproducible.

use coldspray::capi::*;
use coldspray::Scene;
use std::ffi::{CStr, CString};

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 11
    }
    fn pick<'a, T>(&mut self, v: &'a [T]) -> &'a T {
        &v[(self.next() as usize) % v.len()]
    }
    fn float(&mut self) -> f64 {
        *self.pick(&[
            0.0,
            -0.0,
            -1.0,
            1e-300,
            1e300,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            5e-6,
            500.0,
            293.0,
            1e6,
            -500.0,
            3000.0,
            3000.1,
            1356.0,
            4.0,
            200.0,
            201.0,
            0.5,
        ])
    }
}

const KEYS: &[&str] = &[
    "particle.velocity",
    "particle.diameter",
    "particle.temperature",
    "particle.material",
    "particle.shape",
    "particle.length",
    "substrate.kind",
    "substrate.width",
    "substrate.depth",
    "substrate.material",
    "effects.thermal",
    "effects.damage",
    "damage.model",
    "contact.method",
    "adhesion.energy",
    "adhesion.stress",
    "numerics.resolution",
    "numerics.cfl",
    "numerics.end_time",
    "numerics.hourglass",
    "materials.X.base",
    "materials.X.density",
    "nonsense.key",
    "particle",
    "particle.velocity.x",
];

/// 3000 random scene edits (valid and invalid keys, values of every type, NaN, ±∞): `set` and
/// `validate` return Ok or an error that names a field and a reason (a scene too large to
/// build: the keys that size it) — never panic; a valid result parses back.
#[test]
fn scene_edits_never_panic() {
    let mut rng = Rng(7);
    let words = [
        "sphere", "cylinder", "rigid", "sph", "Cu-OFHC", "Ni", "lagrange", "penalty", "true", "x",
        "\"q\"", "[1,2]", "{a=1}", "",
    ];
    for _ in 0..3000 {
        let mut s = Scene::default_scene();
        for _ in 0..3 {
            let key = *rng.pick(KEYS);
            let value = if rng.next().is_multiple_of(2) {
                format!("{}", rng.float())
            } else {
                rng.pick(&words).to_string()
            };
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                (s.set(key, &value), s.validate())
            }));
            // an error names a field of the scene and says why (a scene too large to build
            // names the keys that size it)
            let names_a_field = |e: &coldspray::Error| match e {
                coldspray::Error::InvalidScene { field, reason } => {
                    !field.trim().is_empty() && !reason.trim().is_empty()
                }
                coldspray::Error::TooLarge(why) => why.contains("numerics.resolution"),
                _ => false,
            };
            match r {
                Ok((set, validated)) => {
                    if let Err(e) = &set {
                        assert!(names_a_field(e), "{key} = {value}: set gave {e:?}");
                    }
                    match validated {
                        Ok(()) => {
                            let text = s.to_toml_string().unwrap();
                            assert_eq!(Scene::from_toml_str(&text).unwrap(), s);
                        }
                        Err(e) => {
                            assert!(names_a_field(&e), "{key} = {value}: validate gave {e:?}")
                        }
                    }
                }
                Err(_) => panic!("panic on {key} = {value}"),
            }
        }
    }
}

/// Random byte strings as scene text (including truncated and mutated copies of the default
/// scene) give Ok or an error, never a panic.
#[test]
fn scene_text_never_panics() {
    let mut rng = Rng(11);
    let base = coldspray::scene::DEFAULT_SCENE.as_bytes().to_vec();
    for _ in 0..2000 {
        let mut b = base.clone();
        let cut = (rng.next() as usize) % b.len();
        b.truncate(cut.max(1));
        for _ in 0..(rng.next() % 4) {
            let i = (rng.next() as usize) % b.len();
            b[i] = (rng.next() % 128) as u8;
        }
        let text = String::from_utf8_lossy(&b).to_string();
        let r = std::panic::catch_unwind(|| Scene::from_toml_str(&text).map(|_| ()));
        assert!(r.is_ok(), "panic on {text:?}");
    }
}

/// The C ABI under random inputs: every call returns one of the fixed status codes and, on
/// error, a message; the handle stays usable (reset) and nothing panics across the boundary.
#[test]
fn c_abi_random_inputs() {
    let mut rng = Rng(3);
    let known = [
        CS_OK,
        CS_ERR_NULL,
        CS_ERR_INVALID_ARGUMENT,
        CS_ERR_SCENE,
        CS_ERR_NUMERICAL,
        CS_ERR_IO,
        CS_ERR_PANIC,
        CS_ERR_TOO_LARGE,
    ];
    let scene =
        CString::new("[numerics]\nresolution = 6\n[substrate]\nkind = \"rigid\"\n").unwrap();
    let mut h = std::ptr::null_mut();
    assert_eq!(unsafe { cs_impact_new(scene.as_ptr(), &mut h) }, CS_OK);
    for _ in 0..500 {
        let (v, d, t) = (rng.float(), rng.float(), rng.float());
        let st = unsafe { cs_impact_set_inputs(h, v, d, t) };
        assert!(known.contains(&st), "status {st}");
        assert_ne!(st, CS_ERR_PANIC);
        if st != CS_OK {
            let msg = unsafe { CStr::from_ptr(cs_last_error_message()) }
                .to_string_lossy()
                .to_string();
            assert!(!msg.is_empty());
        }
        let st = unsafe { cs_impact_step(h, rng.float().abs().min(1e-10)) };
        assert!(
            known.contains(&st) && st != CS_ERR_PANIC,
            "step status {st}"
        );
        assert_eq!(unsafe { cs_impact_reset(h) }, CS_OK);
    }
    // random scene texts
    for i in 0..200 {
        let txt = format!(
            "[{}]\n{} = {}\n",
            rng.pick(&["particle", "numerics", "x"]),
            rng.pick(KEYS).rsplit('.').next().unwrap(),
            rng.float()
        );
        let c = CString::new(txt).unwrap();
        let mut h2 = std::ptr::null_mut();
        let st = unsafe { cs_impact_new(c.as_ptr(), &mut h2) };
        assert!(
            known.contains(&st) && st != CS_ERR_PANIC,
            "case {i}: status {st}"
        );
        unsafe { cs_impact_free(h2) };
    }
    unsafe { cs_impact_free(h) };
}
