//! The model side of the FMU: a stream of particle impacts driven through the component API
//! ([`coldspray::Impact`]). Nothing here knows about FMI; the FMI layer (`instance.rs`) owns the
//! call sequence, the communication time and the logging.

use coldspray::scene::Accuracy;
use coldspray::{Error, Impact, Outputs, Scene};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

/// Relative change of an input that counts as a new particle.
pub const INPUT_CHANGE_TOL: f64 = 1e-9;

/// The particle state an impact starts from (the FMU inputs), SI units.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParticleInputs {
    /// Impact speed normal to the substrate, towards it, m/s (> 0).
    pub velocity: f64,
    /// Particle diameter, m (1e-7 to 0.1, checked with the scene).
    pub diameter: f64,
    /// Particle temperature, K (> 0 and below the particle material's melting point).
    pub temperature: f64,
}

impl ParticleInputs {
    /// The particle of `scene`.
    pub fn from_scene(scene: &Scene) -> Self {
        ParticleInputs {
            velocity: scene.particle.velocity,
            diameter: scene.particle.diameter,
            temperature: scene.particle.temperature,
        }
    }

    /// Checks each input alone (finite, positive, within its declared min and max); the
    /// melting point is checked by [`ParticleInputs::validate`] once the particle material is
    /// known.
    pub fn check_value(name: &str, value: f64) -> Result<(), Error> {
        let unit = match name {
            "particle_velocity" => "m/s",
            "particle_diameter" => "m",
            _ => "K",
        };
        if !value.is_finite() || value <= 0.0 {
            return Err(Error::InvalidArgument {
                name: name.into(),
                reason: format!(
                    "must be finite and > 0 {unit}, got {}",
                    coldspray::error::num(value)
                ),
            });
        }
        // the modelDescription's fixed min/max, checked by the setter in every state (the
        // scene checks the same range at initialization: one answer for one value)
        if let (Some(lo), Some(hi)) = crate::variables::declared_range(name) {
            let (l, h): (f64, f64) = (lo.parse().unwrap_or(0.0), hi.parse().unwrap_or(f64::MAX));
            if !(l..=h).contains(&value) {
                return Err(Error::InvalidArgument {
                    name: name.into(),
                    reason: format!(
                        "must be in [{lo}, {hi}] {unit} (the declared min and max), got {}",
                        coldspray::error::num(value)
                    ),
                });
            }
        }
        Ok(())
    }

    /// True when any input differs from `other` by more than 1e-9 relative: a new particle.
    /// (The tolerance absorbs a master's interpolation round-off, e.g. fmpy's linear
    /// interpolation between two equal table values.)
    pub fn differs_from(&self, other: &ParticleInputs) -> bool {
        let ne = |a: f64, b: f64| (a - b).abs() > INPUT_CHANGE_TOL * a.abs().max(b.abs());
        ne(self.velocity, other.velocity)
            || ne(self.diameter, other.diameter)
            || ne(self.temperature, other.temperature)
    }

    /// Checks all inputs against `scene`: each finite and > 0, the temperature below the
    /// particle material's melting point, then the scene's own range checks
    /// ([`Scene::validate`]) with these inputs, errors renamed to the input variables.
    pub fn validate(&self, scene: &Scene) -> Result<(), Error> {
        Self::check_value("particle_velocity", self.velocity)?;
        Self::check_value("particle_diameter", self.diameter)?;
        Self::check_value("particle_temperature", self.temperature)?;
        if let Ok(m) = scene.particle_material() {
            let t_melt = m.jc.t_melt;
            if self.temperature >= t_melt {
                return Err(Error::InvalidArgument {
                    name: "particle_temperature".into(),
                    reason: format!(
                        "must be in (0, {t_melt}) K, below the melting point of particle \
                         material `{}`, got {} K",
                        scene.particle.material, self.temperature
                    ),
                });
            }
        }
        scene_with_inputs(scene, self)
            .validate()
            .map_err(|e| match e {
                Error::InvalidScene { field, reason } => match field.as_str() {
                    "particle.velocity" | "particle.diameter" | "particle.temperature" => {
                        Error::InvalidArgument {
                            name: field.replace('.', "_"),
                            reason,
                        }
                    }
                    _ => Error::InvalidScene { field, reason },
                },
                other => other,
            })
    }
}

/// `scene` with the particle state replaced by `inputs`.
pub fn scene_with_inputs(scene: &Scene, inputs: &ParticleInputs) -> Scene {
    let mut s = scene.clone();
    s.particle.velocity = inputs.velocity;
    s.particle.diameter = inputs.diameter;
    s.particle.temperature = inputs.temperature;
    s
}

/// What one [`ImpactStream::step`] did (for event logging).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepReport {
    /// A new impact was started at the beginning of this step (its 1-based number).
    pub started: Option<u32>,
    /// The current impact became decided or reached its end time during this step.
    pub finished: bool,
    /// The current impact had not been advanced yet and the inputs had changed since it was
    /// built (e.g. set at the start time after fmi2ExitInitializationMode): it was built
    /// again from them, as the inputs of a communication step hold from its beginning.
    pub relatched: bool,
    /// Inputs that differed from the running impact's, waiting for it to end, were replaced
    /// by other values before it ended: that particle is never simulated (reported once per
    /// impact).
    pub replaced: Option<ParticleInputs>,
}

/// A sequence of impacts on one substrate scene. Impact k starts from the inputs latched when it
/// starts; its own clock starts at 0 there. An impact is finished once decided (stuck or
/// rebounded) or once it has been advanced to `numerics.end_time` (the internal steps that end
/// by then are those [`Impact::run`] takes); the outputs then hold. A step taken while the
/// current impact is finished and the inputs differ from the latched ones starts the next
/// impact first.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ImpactStream {
    /// The scene of every impact (the particle fields are replaced by the latched inputs).
    scene: Scene,
    /// Inputs the current impact started from.
    latched: ParticleInputs,
    /// The current impact.
    impact: Impact,
    /// Number of impacts started so far (1 for the first).
    count: u32,
    /// Inputs seen while the current impact runs that differ from its latched ones: the next
    /// impact's, unless replaced before it ends.
    #[serde(default)]
    pending: Option<ParticleInputs>,
    /// A replacement of pending inputs was reported during the current impact.
    #[serde(default)]
    replaced_reported: bool,
    /// Outputs of the current impact, refreshed after every change (not serialized: recomputed).
    #[serde(skip)]
    outputs: Option<Outputs>,
}

impl ImpactStream {
    /// Starts the first impact of `scene` from `inputs`.
    pub fn start(scene: Scene, inputs: ParticleInputs) -> Result<Self, Error> {
        inputs.validate(&scene)?;
        let impact = Impact::new(&scene_with_inputs(&scene, &inputs))?;
        let mut s = ImpactStream {
            scene,
            latched: inputs,
            impact,
            count: 1,
            pending: None,
            replaced_reported: false,
            outputs: None,
        };
        s.refresh();
        Ok(s)
    }

    /// Checks a deserialized stream's solver state before it is stepped
    /// ([`coldspray::Solver::check_layout`]).
    pub fn check_layout(&self) -> Result<(), String> {
        self.impact.solver().check_layout()
    }

    /// Recomputes the cached outputs (after construction, a step or deserialization).
    pub fn refresh(&mut self) {
        self.outputs = Some(self.impact.outputs());
    }

    /// True once the current impact is decided, or its communication time or simulated time
    /// reached `end_time` (no internal step is left before `end_time`).
    pub fn is_finished(&self) -> bool {
        let end = self.scene.numerics.end_time;
        let simulated = match &self.outputs {
            Some(o) => o.time,
            None => self.impact.outputs().time,
        };
        self.impact.is_decided() || self.impact.time() >= end * (1.0 - 1e-12) || simulated >= end
    }

    /// Advances by `h` seconds of communication time with the inputs currently applied.
    /// A finished impact holds its outputs; if `inputs` differ from its latched inputs, the
    /// next impact starts from them first.
    pub fn step(&mut self, h: f64, inputs: ParticleInputs) -> Result<StepReport, Error> {
        let mut report = StepReport::default();
        let changed = inputs.differs_from(&self.latched);
        if changed && self.unstarted() {
            // not advanced yet: the inputs of this step are the impact's (FMI 2.0: inputs set
            // before fmi2DoStep hold from the step's beginning)
            inputs.validate(&self.scene)?;
            self.impact = Impact::new(&scene_with_inputs(&self.scene, &inputs))?;
            self.latched = inputs;
            self.refresh();
            report.relatched = true;
        } else if self.is_finished() && changed {
            inputs.validate(&self.scene)?;
            self.impact = Impact::new(&scene_with_inputs(&self.scene, &inputs))?;
            self.latched = inputs;
            self.count += 1;
            self.pending = None;
            self.replaced_reported = false;
            self.refresh();
            report.started = Some(self.count);
        } else if !self.is_finished() {
            let now = changed.then_some(inputs);
            if let Some(p) = self.pending {
                if !self.replaced_reported && now.is_none_or(|n| n.differs_from(&p)) {
                    report.replaced = Some(p);
                    self.replaced_reported = true;
                }
            }
            self.pending = now;
        }
        if !self.is_finished() {
            self.impact.step(h)?;
            self.refresh();
            report.finished = self.is_finished();
        }
        Ok(report)
    }

    /// The current impact has not been advanced yet: changed inputs rebuild it.
    fn unstarted(&self) -> bool {
        self.impact.time() == 0.0 && !self.impact.is_decided()
    }

    /// Whether [`ImpactStream::step`]`(h, inputs)` does solver work: builds an impact (a
    /// rebuild before the first step, or the next impact) or takes an internal step. The FMU
    /// runs only such steps on its worker threads: handing a held step to them cost 12–20 µs
    /// of thread wake-ups against ≈ 1 µs done in place.
    pub fn needs_solver(&self, h: f64, inputs: &ParticleInputs) -> bool {
        let changed = inputs.differs_from(&self.latched);
        (changed && (self.unstarted() || self.is_finished()))
            || (!self.is_finished() && self.impact.steps_within(h))
    }

    /// Outputs of the current impact (`None` only before [`ImpactStream::refresh`]).
    pub fn outputs(&self) -> Option<&Outputs> {
        self.outputs.as_ref()
    }

    /// Number of impacts started so far.
    pub fn count(&self) -> u32 {
        self.count
    }

    /// The inputs the current impact started from.
    pub fn latched(&self) -> &ParticleInputs {
        &self.latched
    }

    /// The scene of the impacts.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }
}

/// Everything behind the FMU variables: parameters (a scene), the scene text, the inputs and the
/// impact stream. This is what an FMU state snapshot copies.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Data {
    /// Parameter values: the default scene with the parameters set by the master (an accuracy
    /// preset filled into what is not set explicitly); after initialization the effective
    /// scene (with the `scene` text applied).
    pub scene: Scene,
    /// TOML text supplying the keys no parameter was set for (empty: none).
    pub scene_text: String,
    /// Scene keys (`numerics.resolution`, ...) of the parameters set through fmi2Set* since
    /// instantiation or reset. They win over the `scene` text and, for `numerics.resolution`,
    /// over an accuracy preset, whatever the order of the calls.
    pub explicit: BTreeSet<String>,
    /// Scene keys of the parameters set through fmi2Set* to their start value: they count as
    /// not set (many importers set every parameter to its start value; that must not cancel
    /// the `scene` text or a preset), and fmi2ExitInitializationMode warns of each one the
    /// text or a preset then gives another value.
    #[serde(default)]
    pub set_to_start: BTreeSet<String>,
    /// The resolution (particles across the diameter) and Courant number of the default scene:
    /// what no preset gives for the keys not set explicitly.
    pub default_numerics: (u32, f64),
    /// Current input values.
    pub inputs: ParticleInputs,
    /// The impacts (after initialization).
    pub stream: Option<ImpactStream>,
}

impl Data {
    /// Start values: `default_scene`, its particle as inputs, no impact yet.
    pub fn new(default_scene: &Scene) -> Self {
        Data {
            scene: default_scene.clone(),
            scene_text: String::new(),
            explicit: BTreeSet::new(),
            set_to_start: BTreeSet::new(),
            default_numerics: (
                default_scene.numerics.resolution,
                default_scene.numerics.cfl,
            ),
            inputs: ParticleInputs::from_scene(default_scene),
            stream: None,
        }
    }

    /// Was the parameter of scene key `key` set explicitly?
    pub fn is_explicit(&self, key: &str) -> bool {
        self.explicit.contains(key)
    }

    /// Sets the accuracy preset (`None`: no preset) and fills in the resolution and Courant
    /// number it gives (without a preset: the default scene's), except those set explicitly:
    /// the same result whether `resolution` was set before or after.
    pub fn set_accuracy(&mut self, a: Option<Accuracy>) {
        let (res, cfl) = a.map_or(self.default_numerics, Accuracy::numerics);
        let keep_res = self.is_explicit("numerics.resolution");
        let keep_cfl = self.is_explicit("numerics.cfl");
        let n = &mut self.scene.numerics;
        n.accuracy = a;
        if !keep_res {
            n.resolution = res;
        }
        if !keep_cfl {
            n.cfl = cfl;
        }
    }

    /// The scene the impacts run: the parameters, then every key the `scene` text sets except
    /// the explicitly set parameters' (which win), with the notes on those overridden.
    pub fn effective_scene(&self) -> Result<(Scene, Vec<Overridden>), Error> {
        if self.scene_text.trim().is_empty() {
            return Ok((self.scene.clone(), Vec::new()));
        }
        overlay_scene(&self.scene, &self.scene_text, &self.explicit)
    }

    /// The outputs of the current impact (`None` before initialization).
    pub fn outputs(&self) -> Option<&Outputs> {
        self.stream.as_ref().and_then(|s| s.outputs())
    }
}

/// A key that the `scene` text sets to one value and an explicitly set parameter to another:
/// the parameter's value is used.
#[derive(Clone, Debug, PartialEq)]
pub struct Overridden {
    /// Dotted scene key, e.g. `numerics.resolution`.
    pub key: String,
    /// The value the text gives (TOML).
    pub text_value: String,
    /// The parameter's value, used (TOML; `""` for a cleared accuracy preset).
    pub value: String,
}

/// Parses and validates a complete scene from TOML text.
pub fn parse_scene(text: &str) -> Result<Scene, Error> {
    Scene::from_toml_str(text)
}

/// `base` with every key that the TOML `text` sets replaced (tables merged recursively),
/// except the keys in `explicit`: those keep `base`'s value (each one the text sets to another
/// value is returned). An accuracy preset the text or an explicit parameter names fills in
/// the resolution and Courant number that neither sets (as in a scene file).
pub fn overlay_scene(
    base: &Scene,
    text: &str,
    explicit: &BTreeSet<String>,
) -> Result<(Scene, Vec<Overridden>), Error> {
    let overlay: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| Error::Parse(format!("parameter `scene`: {e}")))?;
    let base_table = toml::Table::try_from(base).map_err(|e| Error::Parse(e.to_string()))?;
    let mut merged = base_table.clone();
    coldspray::scene::merge_tables(&mut merged, overlay.clone());
    let mut overridden = Vec::new();
    for key in explicit {
        let path: Vec<&str> = key.split('.').collect();
        let kept = lookup_path(&base_table, &path);
        if let Some(t) = lookup_path(&overlay, &path) {
            if !kept.is_some_and(|k| same_value(k, t)) {
                overridden.push(Overridden {
                    key: key.clone(),
                    text_value: t.to_string(),
                    value: kept.map_or_else(|| "\"\"".to_string(), |k| k.to_string()),
                });
            }
        }
        set_path(&mut merged, &path, kept.cloned());
    }
    let mut scene = toml::Value::Table(merged)
        .try_into::<Scene>()
        .map_err(|e| Error::Parse(format!("parameter `scene`: {e}")))?;
    // The preset fills what neither the text nor a parameter sets explicitly.
    let mut given = overlay
        .get("numerics")
        .and_then(|n| n.as_table())
        .cloned()
        .unwrap_or_default();
    for key in explicit {
        if let Some(k) = key.strip_prefix("numerics.") {
            given.insert(k.to_string(), toml::Value::Boolean(true));
        }
    }
    if given.contains_key("accuracy") {
        let t = toml::Table::from_iter([("numerics".to_string(), toml::Value::Table(given))]);
        scene.fill_accuracy_preset(&t);
    }
    Ok((scene, overridden))
}

/// The value at a dotted path of `t` (`None`: not set).
fn lookup_path<'a>(t: &'a toml::Table, path: &[&str]) -> Option<&'a toml::Value> {
    let (last, dirs) = path.split_last()?;
    let mut t = t;
    for d in dirs {
        t = t.get(*d)?.as_table()?;
    }
    t.get(*last)
}

/// Sets (or, with `None`, removes) the value at a dotted path of `t`, creating sections.
fn set_path(t: &mut toml::Table, path: &[&str], v: Option<toml::Value>) {
    let Some((last, dirs)) = path.split_last() else {
        return;
    };
    let mut t = t;
    for d in dirs {
        let entry = t
            .entry(d.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if !entry.is_table() {
            *entry = toml::Value::Table(toml::Table::new());
        }
        let Some(next) = entry.as_table_mut() else {
            return;
        };
        t = next;
    }
    match v {
        Some(v) => {
            t.insert(last.to_string(), v);
        }
        None => {
            t.remove(*last);
        }
    }
}

/// Equal TOML values, an integer equal to a float counting as equal (`293` and `293.0`).
/// `scene`'s value at the dotted `key` as TOML text, if it differs from `value` (a key the
/// scene leaves unset, such as no accuracy preset, reads as `""`).
pub fn scene_value_other_than(scene: &Scene, key: &str, value: &toml::Value) -> Option<String> {
    let table = toml::Table::try_from(scene).ok()?;
    let path: Vec<&str> = key.split('.').collect();
    let empty = toml::Value::String(String::new());
    let at = lookup_path(&table, &path).unwrap_or(&empty);
    (!same_value(at, value)).then(|| at.to_string())
}

fn same_value(a: &toml::Value, b: &toml::Value) -> bool {
    use toml::Value::{Float, Integer};
    match (a, b) {
        (Integer(i), Float(x)) | (Float(x), Integer(i)) => *i as f64 == *x,
        _ => a == b,
    }
}

/// Keys of `[particle]` that the TOML `text` sets and that the inputs override.
pub fn particle_keys_in(text: &str) -> Vec<&'static str> {
    let Ok(t) = text.parse::<toml::Table>() else {
        return Vec::new();
    };
    let Some(toml::Value::Table(p)) = t.get("particle") else {
        return Vec::new();
    };
    ["velocity", "diameter", "temperature"]
        .into_iter()
        .filter(|k| p.contains_key(*k))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The `scene` text overrides only the keys it sets; the rest keeps the parameter values.
    #[test]
    fn overlay_replaces_only_given_keys() {
        let mut base = Scene::default();
        base.numerics.resolution = 9;
        base.adhesion.energy = 3.0;
        let (s, overridden) = overlay_scene(
            &base,
            "[numerics]\nresolution = 6\n[substrate]\nkind = \"rigid\"\n",
            &BTreeSet::new(),
        )
        .unwrap();
        assert!(overridden.is_empty());
        assert_eq!(s.numerics.resolution, 6);
        assert_eq!(s.substrate.kind, coldspray::scene::SubstrateKind::Rigid);
        assert_eq!(s.adhesion.energy, 3.0);
        assert_eq!(s.numerics.end_time, base.numerics.end_time);
    }

    fn keys(k: &[&str]) -> BTreeSet<String> {
        k.iter().map(|s| s.to_string()).collect()
    }

    /// Explicitly set parameters win over the scene text, which supplies everything else; each
    /// key the text sets to another value is reported, one it sets to the same value is not.
    #[test]
    fn explicit_parameters_win_over_the_text() {
        let mut base = Scene::default();
        base.numerics.resolution = 20;
        base.substrate.kind = coldspray::scene::SubstrateKind::Rigid;
        base.substrate.temperature = 400.0;
        let text = "[numerics]\nresolution = 6\nend_time = 1e-7\n\
                    [substrate]\nkind = \"sph\"\ntemperature = 400\n";
        let explicit = keys(&[
            "numerics.resolution",
            "substrate.kind",
            "substrate.temperature",
        ]);
        let (s, overridden) = overlay_scene(&base, text, &explicit).unwrap();
        assert_eq!(s.numerics.resolution, 20);
        assert_eq!(s.substrate.kind, coldspray::scene::SubstrateKind::Rigid);
        assert_eq!(s.numerics.end_time, 1e-7, "the text supplies the rest");
        let got: Vec<(&str, &str, &str)> = overridden
            .iter()
            .map(|o| (o.key.as_str(), o.text_value.as_str(), o.value.as_str()))
            .collect();
        assert_eq!(
            got,
            [
                ("numerics.resolution", "6", "20"),
                ("substrate.kind", "\"sph\"", "\"rigid\""),
            ]
        );
    }

    /// An accuracy preset, in the text or a parameter, fills only what neither the text nor a
    /// parameter sets explicitly; an explicitly cleared preset wins over the text's.
    #[test]
    fn preset_fills_only_what_is_not_set_explicitly() {
        let (draft_res, draft_cfl) = Accuracy::Draft.numerics();
        let mut base = Scene::default();
        base.numerics.resolution = 20;
        let text = "[numerics]\naccuracy = \"draft\"\n";
        let (s, o) = overlay_scene(&base, text, &keys(&["numerics.resolution"])).unwrap();
        assert_eq!((s.numerics.resolution, s.numerics.cfl), (20, draft_cfl));
        assert!(o.is_empty());
        let (s, _) = overlay_scene(&base, text, &BTreeSet::new()).unwrap();
        assert_eq!(
            (s.numerics.resolution, s.numerics.cfl),
            (draft_res, draft_cfl)
        );
        // accuracy = "" set explicitly: no preset, whatever the text says
        let (s, o) = overlay_scene(&base, text, &keys(&["numerics.accuracy"])).unwrap();
        assert_eq!(s.numerics.accuracy, None);
        assert_eq!(s.numerics.resolution, 20);
        assert_eq!(o.len(), 1);
        assert_eq!(
            (o[0].text_value.as_str(), o[0].value.as_str()),
            ("\"draft\"", "\"\"")
        );
        // the parameter's preset, the text's resolution
        let mut fine = Scene::default();
        fine.apply_accuracy(Accuracy::Fine);
        let (s, _) = overlay_scene(
            &fine,
            "[numerics]\nresolution = 6\n",
            &keys(&["numerics.accuracy"]),
        )
        .unwrap();
        assert_eq!(
            (s.numerics.accuracy, s.numerics.resolution, s.numerics.cfl),
            (Some(Accuracy::Fine), 6, Accuracy::Fine.numerics().1)
        );
    }

    /// Unknown keys in the scene text are rejected (the scene schema denies unknown fields).
    #[test]
    fn overlay_rejects_unknown_keys() {
        let e = overlay_scene(
            &Scene::default(),
            "[numerics]\nresolutoin = 6\n",
            &BTreeSet::new(),
        )
        .unwrap_err();
        assert!(e.to_string().contains("resolutoin"), "{e}");
    }

    /// Non-positive or non-finite inputs are rejected with the variable name and its range.
    #[test]
    fn bad_inputs_name_the_variable() {
        for (name, v) in [
            ("particle_velocity", 0.0),
            ("particle_diameter", -1e-6),
            ("particle_diameter", f64::NAN),
            ("particle_temperature", f64::INFINITY),
        ] {
            let e = ParticleInputs::check_value(name, v)
                .unwrap_err()
                .to_string();
            assert!(e.contains(name) && e.contains("> 0"), "{e}");
        }
        assert!(ParticleInputs::check_value("particle_velocity", 1.0).is_ok());
    }

    /// Inputs are checked against the scene: above the copper particle's melting point
    /// (1356 K, physics.md §2) and outside the scene's speed range name the input variable.
    #[test]
    fn inputs_validated_against_scene() {
        let scene = Scene::default_scene();
        let ok = ParticleInputs::from_scene(&scene);
        assert!(ok.validate(&scene).is_ok());
        let hot = ParticleInputs {
            temperature: 2000.0,
            ..ok
        };
        let e = hot.validate(&scene).unwrap_err().to_string();
        assert!(
            e.contains("particle_temperature") && e.contains("melting point"),
            "{e}"
        );
        let fast = ParticleInputs {
            velocity: 5000.0,
            ..ok
        };
        let e = fast.validate(&scene).unwrap_err().to_string();
        assert!(e.contains("particle_velocity"), "{e}");
    }

    /// Round-off of an interpolating master is not a new particle; a real change is.
    #[test]
    fn input_change_detection() {
        let a = ParticleInputs {
            velocity: 500.0,
            diameter: 20e-6,
            temperature: 293.0,
        };
        let noisy = ParticleInputs {
            velocity: 499.99999999999994,
            ..a
        };
        assert!(!noisy.differs_from(&a));
        assert!(ParticleInputs {
            velocity: 500.001,
            ..a
        }
        .differs_from(&a));
        assert!(ParticleInputs {
            diameter: 21e-6,
            ..a
        }
        .differs_from(&a));
        assert!(ParticleInputs {
            temperature: 294.0,
            ..a
        }
        .differs_from(&a));
    }

    #[test]
    fn particle_keys_are_found() {
        assert_eq!(
            particle_keys_in("[particle]\nvelocity = 3.0\nmaterial = \"x\"\n"),
            vec!["velocity"]
        );
        assert!(particle_keys_in("[numerics]\nresolution = 6\n").is_empty());
    }
}
