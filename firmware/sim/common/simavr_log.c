#include "common/simavr_log.h"

#include <stdarg.h>
#include <stdio.h>

static void logger(avr_t* avr, const int level, const char* format, va_list ap) {
  const int max_level = avr != NULL ? avr->log : LOG_ERROR;
  if (level > max_level) {
    return;
  }
  fputs("simavr: ", stderr);
  vfprintf(stderr, format, ap);
}

void simavr_log_install(void) { avr_global_logger_set(logger); }
