<?xml version="1.0" encoding="UTF-8"?>
<!-- Generated from the variable table in fmu/src/variables.rs by gen_model_description. Do not edit. -->
<fmiModelDescription fmiVersion="2.0" modelName="ColdSprayImpact" guid="{caa62672-dd46-4471-a84c-e0784e45b8d2}" description="Cold-spray particle impact (TLSPH, Johnson-Cook, pinball contact, Dugdale adhesion): a stream of particle impacts, one per input change" generationTool="coldspray-fmu 0.1.0" version="0.1.0" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="ColdSprayImpact" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>
  <UnitDefinitions>
    <Unit name="1"><BaseUnit/></Unit>
    <Unit name="J"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="J/m2"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="K"><BaseUnit K="1"/></Unit>
    <Unit name="Pa"><BaseUnit kg="1" m="-1" s="-2"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logEvents" description="Impacts started and decided, initialization"/>
    <Category name="logStatusWarning" description="Warnings (always logged)"/>
    <Category name="logStatusDiscard" description="Status queries the FMU cannot answer (fmi2Discard)"/>
    <Category name="logStatusError" description="Errors (always logged)"/>
    <Category name="logStatusFatal" description="Fatal errors (always logged)"/>
    <Category name="logAll" description="Everything, including every doStep"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="3e-7" stepSize="1e-9"/>
  <ModelVariables>
    <!-- index 1 --><ScalarVariable name="particle_velocity" valueReference="1" description="Impact speed of the particle, normal to the substrate, towards it, m/s (in [1e-3, 3000]); latched when an impact starts" causality="input" variability="continuous"><Real unit="m/s" min="1e-3" max="3000" start="500"/></ScalarVariable>
    <!-- index 2 --><ScalarVariable name="particle_diameter" valueReference="2" description="Particle diameter, m (1e-7 to 0.1); latched when an impact starts" causality="input" variability="continuous"><Real unit="m" min="1e-7" max="0.1" start="2e-5"/></ScalarVariable>
    <!-- index 3 --><ScalarVariable name="particle_temperature" valueReference="3" description="Particle temperature, K (&gt; 0, below the particle material&apos;s melting point); latched when an impact starts" causality="input" variability="continuous"><Real unit="K" start="293"/></ScalarVariable>
    <!-- index 4 --><ScalarVariable name="sticking_state" valueReference="10" description="Outcome of the current impact: 0 undecided, 1 stuck, 2 rebounded, 3 fragmented (largest intact fragment below half the particle mass; damage scenes)" causality="output" variability="discrete" initial="calculated"><Integer/></ScalarVariable>
    <!-- index 5 --><ScalarVariable name="rebound_velocity" valueReference="11" description="Particle centre-of-mass velocity normal to the substrate after separation, m/s, positive away from it (0 unless rebounded)" causality="output" variability="continuous" initial="calculated"><Real unit="m/s"/></ScalarVariable>
    <!-- index 6 --><ScalarVariable name="adhesion_energy" valueReference="12" description="Energy dissipated by the adhesion links, J" causality="output" variability="continuous" initial="calculated"><Real unit="J"/></ScalarVariable>
    <!-- index 7 --><ScalarVariable name="plastic_work" valueReference="13" description="Plastic work, J" causality="output" variability="continuous" initial="calculated"><Real unit="J"/></ScalarVariable>
    <!-- index 8 --><ScalarVariable name="max_temperature" valueReference="14" description="Highest particle temperature reached, K" causality="output" variability="continuous" initial="calculated"><Real unit="K"/></ScalarVariable>
    <!-- index 9 --><ScalarVariable name="energy_error" valueReference="15" description="Relative energy-ledger error |E - E0| / E0 (dimensionless)" causality="output" variability="continuous" initial="calculated"><Real unit="1"/></ScalarVariable>
    <!-- index 10 --><ScalarVariable name="restitution" valueReference="16" description="Coefficient of restitution rebound_velocity / impact velocity (dimensionless)" causality="output" variability="continuous" initial="calculated"><Real unit="1"/></ScalarVariable>
    <!-- index 11 --><ScalarVariable name="contact_time" valueReference="17" description="Time from first to last contact of the current impact, s" causality="output" variability="continuous" initial="calculated"><Real unit="s"/></ScalarVariable>
    <!-- index 12 --><ScalarVariable name="impact_count" valueReference="18" description="Number of impacts started so far, 1 from initialization mode on (the impact fmi2ExitInitializationMode starts at the start time); the current impact&apos;s number" causality="output" variability="discrete" initial="calculated"><Integer/></ScalarVariable>
    <!-- index 13 --><ScalarVariable name="particle_material" valueReference="100" description="Particle material name (library or [materials.NAME] of the scene text) [scene key particle.material]" causality="parameter" variability="fixed" initial="exact"><String start="Cu-OFHC"/></ScalarVariable>
    <!-- index 14 --><ScalarVariable name="substrate_material" valueReference="101" description="Substrate material name (for substrate_kind &quot;sph&quot;) [scene key substrate.material]" causality="parameter" variability="fixed" initial="exact"><String start="Cu-OFHC"/></ScalarVariable>
    <!-- index 15 --><ScalarVariable name="substrate_kind" valueReference="102" description="Substrate kind: &quot;rigid&quot; (frictionless wall at z = 0) or &quot;sph&quot; (deformable TLSPH block) [scene key substrate.kind]" causality="parameter" variability="fixed" initial="exact"><String start="sph"/></ScalarVariable>
    <!-- index 16 --><ScalarVariable name="substrate_temperature" valueReference="103" description="Initial substrate temperature, K [scene key substrate.temperature]" causality="parameter" variability="fixed" initial="exact"><Real unit="K" start="293"/></ScalarVariable>
    <!-- index 17 --><ScalarVariable name="resolution" valueReference="104" description="SPH particles across the particle diameter (dimensionless), 4..=200 [scene key numerics.resolution]" causality="parameter" variability="fixed" initial="exact"><Integer min="4" max="200" start="12"/></ScalarVariable>
    <!-- index 18 --><ScalarVariable name="adhesion_energy_density" valueReference="105" description="Effective adhesion (bonding) energy G_adh, J/m2 (in [0, 1e4]) [scene key adhesion.energy]" causality="parameter" variability="fixed" initial="exact"><Real unit="J/m2" min="0" max="1e4" start="20"/></ScalarVariable>
    <!-- index 19 --><ScalarVariable name="adhesion_stress" valueReference="106" description="Dugdale adhesion stress sigma_adh, Pa (in [1e5, 1e11]; critical opening G_adh / sigma_adh) [scene key adhesion.stress]" causality="parameter" variability="fixed" initial="exact"><Real unit="Pa" min="1e5" max="1e11" start="2e8"/></ScalarVariable>
    <!-- index 20 --><ScalarVariable name="effect_plasticity" valueReference="107" description="Johnson-Cook plasticity (false: elastic) [scene key effects.plasticity]" causality="parameter" variability="fixed" initial="exact"><Boolean start="true"/></ScalarVariable>
    <!-- index 21 --><ScalarVariable name="effect_strain_rate" valueReference="108" description="Strain-rate hardening term of Johnson-Cook [scene key effects.strain_rate]" causality="parameter" variability="fixed" initial="exact"><Boolean start="true"/></ScalarVariable>
    <!-- index 22 --><ScalarVariable name="effect_thermal" valueReference="109" description="Adiabatic heating and thermal softening [scene key effects.thermal]" causality="parameter" variability="fixed" initial="exact"><Boolean start="true"/></ScalarVariable>
    <!-- index 23 --><ScalarVariable name="effect_damage" valueReference="110" description="Damage (model from the scene&apos;s [damage] table) [scene key effects.damage]" causality="parameter" variability="fixed" initial="exact"><Boolean start="false"/></ScalarVariable>
    <!-- index 24 --><ScalarVariable name="effect_adhesion" valueReference="111" description="Dugdale adhesion between particle and substrate [scene key effects.adhesion]" causality="parameter" variability="fixed" initial="exact"><Boolean start="true"/></ScalarVariable>
    <!-- index 25 --><ScalarVariable name="contact_method" valueReference="112" description="Pinball contact: &quot;lagrange&quot; (Lagrange multipliers) or &quot;penalty&quot; [scene key contact.method]" causality="parameter" variability="fixed" initial="exact"><String start="lagrange"/></ScalarVariable>
    <!-- index 26 --><ScalarVariable name="end_time" valueReference="113" description="Longest simulated time of one impact, s (an impact ends earlier once decided) [scene key numerics.end_time]" causality="parameter" variability="fixed" initial="exact"><Real unit="s" start="3e-7"/></ScalarVariable>
    <!-- index 27 --><ScalarVariable name="scene" valueReference="114" description="Scene TOML text supplying every key it sets, except those of the parameters set explicitly through fmi2Set* to a value other than their start value (those win; each key the text sets to another value is logged as a warning at fmi2ExitInitializationMode, and so is each parameter set to its start value that the text or a preset replaces); empty: the parameters on the default scene resources/default.toml. The inputs still drive each impact&apos;s particle" causality="parameter" variability="fixed" initial="exact"><String start=""/></ScalarVariable>
    <!-- index 28 --><ScalarVariable name="accuracy" valueReference="115" description="Accuracy preset: &quot;draft&quot;, &quot;standard&quot; or &quot;fine&quot; (sets the Courant number, and the resolution unless resolution is set explicitly: an explicit resolution wins whatever the order of the fmi2Set calls, as beside accuracy in a scene file, unless it is set to its start value, which counts as not set (a warning at fmi2ExitInitializationMode says so); empty: no preset, the resolution as set or its start value and the default Courant number). Measured on the default scene (2 threads, the 2-core build host): draft = resolution 8, Courant 0.5, about 1 s per impact, rebound velocity without adhesion 42 % above resolution 28 (79 % above 40); standard = 16, 0.45, 10-19 s, within 1.6 % of 28 (24 % above 40); fine = 24, 0.3, about 130 s, within 1.0 % of 28 (25 % above 40). Neither the rebound (it drops from resolution 32 on) nor the critical diameter (11.86-12.07 / 29.02-29.47 / 34.90-35.89 um at 500 m/s) is converged at any preset: README, What accuracy costs [scene key numerics.accuracy]" causality="parameter" variability="fixed" initial="exact"><String start=""/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="4" dependencies=""/>
      <Unknown index="5" dependencies=""/>
      <Unknown index="6" dependencies=""/>
      <Unknown index="7" dependencies=""/>
      <Unknown index="8" dependencies=""/>
      <Unknown index="9" dependencies=""/>
      <Unknown index="10" dependencies=""/>
      <Unknown index="11" dependencies=""/>
      <Unknown index="12" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="4"/>
      <Unknown index="5"/>
      <Unknown index="6"/>
      <Unknown index="7"/>
      <Unknown index="8"/>
      <Unknown index="9"/>
      <Unknown index="10"/>
      <Unknown index="11"/>
      <Unknown index="12"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
