/* The FMI 2.0 logger is C-variadic, which stable Rust cannot define. This shim is the logger
   the importer hands to FMI 2 FMUs: it formats the message with vsnprintf and passes the
   finished string to a Rust callback. */
#include <stdarg.h>
#include <stdio.h>

typedef void (*tworotor_log_sink)(void *env, const char *instance, int status,
                                  const char *category, const char *message);

/* Set once by the Rust side before any FMU is instantiated. */
static tworotor_log_sink sink = 0;

void tworotor_fmi2_set_sink(tworotor_log_sink s) { sink = s; }

void tworotor_fmi2_logger(void *env, const char *instance, int status,
                          const char *category, const char *message, ...) {
    char buf[2048];
    va_list ap;
    if (!sink) return;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message ? message : "", ap);
    va_end(ap);
    sink(env, instance ? instance : "", status, category ? category : "", buf);
}
