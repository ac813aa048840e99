/* The FMI 2.0 logger of the Rust co-simulation master (src/master/).
 *
 * fmi2CallbackLogger is C-variadic and `message` is a printf format; stable Rust cannot define
 * a variadic function, so this formats the message with vsnprintf and passes the text to the
 * Rust record function. `env` (the componentEnvironment the master gave the FMU) points to the
 * master's LogSink (src/master/fmi2.rs), a repr(C) struct whose first member is that function:
 * the Rust side is reached through the pointer, not through an exported symbol. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

/* `status` is the fmi2Status as int; `msg` is NUL-terminated, borrowed for the call. */
typedef void (*record_fn)(void *env, const char *instance, int status, const char *category,
                          const char *msg);

static void record(void *env, const char *instance, int status, const char *category,
                   const char *msg) {
    if (env == NULL) {
        /* an FMU that lost its componentEnvironment: the message is still shown */
        fprintf(stderr, "[status %d] %s %s: %s\n", status, instance ? instance : "",
                category ? category : "", msg);
        return;
    }
    (*(record_fn *)env)(env, instance, status, category, msg);
}

/* fmi2CallbackLogger-compatible (fmi2Status is an int-sized C enum). */
void coldspray_master_logger(void *env, const char *instance, int status, const char *category,
                             const char *message, ...) {
    char small[1024];
    va_list ap;
    int n;

    if (message == NULL) {
        record(env, instance, status, category, "(NULL message)");
        return;
    }
    va_start(ap, message);
    n = vsnprintf(small, sizeof small, message, ap);
    va_end(ap);
    if (n < 0) {
        record(env, instance, status, category, message);
        return;
    }
    if ((size_t)n < sizeof small) {
        record(env, instance, status, category, small);
        return;
    }
    /* Longer than the stack buffer: format again into a heap buffer of the exact size. */
    {
        char *big = malloc((size_t)n + 1);
        if (big == NULL) {
            record(env, instance, status, category, small);
            return;
        }
        va_start(ap, message);
        vsnprintf(big, (size_t)n + 1, message, ap);
        va_end(ap);
        record(env, instance, status, category, big);
        free(big);
    }
}
