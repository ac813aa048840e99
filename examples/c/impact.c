/* One cold-spray impact through the coldspray C ABI (src/coldspray.h).
 *
 * Usage: impact [SCENE.toml|-] [VELOCITY_M_S DIAMETER_M TEMPERATURE_K]
 *   SCENE.toml  scene file; "-" or nothing: the embedded default scene
 *   the three numbers override the particle inputs (m/s, m, K)
 *
 * Steps the impact in chunks of 1 ns until the outcome is decided or the scene's end time is
 * reached, then prints the outcome, rebound velocity and adhesion energy as `key: value` lines.
 * Exit status 0 on success, 1 on an error from the library, 2 on bad usage.
 *
 * Build (from the repository root, after `cargo build --release`):
 *   cc -std=c99 -Isrc examples/c/impact.c -Ltarget/release -lcoldspray \
 *      -Wl,-rpath,$PWD/target/release -o examples/c/impact
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "coldspray.h"

/* Prints the failed call, its status and the library's message (owned by the library). */
static int fail(const char *what, CsStatus status) {
    fprintf(stderr, "impact: %s failed (status %d): %s\n", what, (int)status,
            cs_last_error_message());
    return 1;
}

static int parse_number(const char *text, double *out) {
    char *end = NULL;
    *out = strtod(text, &end);
    return end != text && *end == '\0';
}

static const char *outcome_name(int code) {
    switch (code) {
    case CS_OUTCOME_UNDECIDED: return "undecided";
    case CS_OUTCOME_STUCK: return "stuck";
    case CS_OUTCOME_REBOUNDED: return "rebounded";
    case CS_OUTCOME_FRAGMENTED: return "fragmented";
    default: return "?";
    }
}

int main(int argc, char **argv) {
    const double chunk = 1e-9; /* s */
    CsImpact *impact = NULL;   /* owned here, released with cs_impact_free */
    CsOutputs out;             /* caller-owned storage filled by cs_impact_get_outputs */
    CsStatus status;
    double end_time;
    int outcome;

    if (cs_abi_version() != CS_ABI_VERSION) {
        fprintf(stderr, "coldspray library ABI %d, this program was built for %d: rebuild it\n",
                cs_abi_version(), CS_ABI_VERSION);
        return 1;
    }
    if (argc != 1 && argc != 2 && argc != 5) {
        fprintf(stderr, "usage: %s [SCENE.toml|-] [VELOCITY_M_S DIAMETER_M TEMPERATURE_K]\n",
                argv[0]);
        return 2;
    }
    if (argc >= 2 && strcmp(argv[1], "-") != 0) {
        status = cs_impact_new_from_path(argv[1], &impact);
    } else {
        status = cs_impact_new(NULL, &impact); /* NULL: the embedded default scene */
    }
    if (status != CS_OK) return fail("creating the impact", status);

    if (argc == 5) {
        double v, d, t;
        if (!parse_number(argv[2], &v) || !parse_number(argv[3], &d) ||
            !parse_number(argv[4], &t)) {
            fprintf(stderr, "impact: velocity, diameter and temperature must be numbers\n");
            cs_impact_free(impact);
            return 2;
        }
        status = cs_impact_set_inputs(impact, v, d, t);
        if (status != CS_OK) {
            fail("setting the inputs", status);
            cs_impact_free(impact);
            return 1;
        }
    }

    end_time = cs_impact_end_time(impact);
    for (;;) {
        double now, dt;
        outcome = cs_impact_outcome(impact);
        if (outcome < 0) {
            fprintf(stderr, "impact: reading the outcome failed: %s\n", cs_last_error_message());
            cs_impact_free(impact);
            return 1;
        }
        now = cs_impact_time(impact);
        if (outcome != CS_OUTCOME_UNDECIDED || now >= end_time * (1.0 - 1e-12)) break;
        dt = end_time - now < chunk ? end_time - now : chunk;
        status = cs_impact_step(impact, dt);
        if (status != CS_OK) {
            fail("stepping", status);
            cs_impact_free(impact);
            return 1;
        }
    }

    status = cs_impact_get_outputs(impact, &out);
    if (status != CS_OK) {
        fail("reading the outputs", status);
        cs_impact_free(impact);
        return 1;
    }
    printf("coldspray: %s\n", cs_version());
    printf("outcome: %s\n", outcome_name(out.outcome));
    printf("outcome_code: %d\n", out.outcome);
    printf("time_s: %.17g\n", out.time);
    printf("rebound_velocity_m_s: %.17g\n", out.rebound_velocity);
    printf("adhesion_energy_J: %.17g\n", out.adhesion_energy);
    printf("particles: %llu\n", (unsigned long long)out.particles);
    printf("fragments: %llu\n", (unsigned long long)out.fragments);
    printf("largest_fragment_mass_kg: %.17g\n", out.largest_fragment_mass);
    cs_impact_free(impact);
    return 0;
}
