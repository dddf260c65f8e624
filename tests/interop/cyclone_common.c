/* See cyclone_common.h. */
#include "cyclone_common.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

const char* pf_program = "powerflex-cyclone";

void pf_die(const char* what, dds_return_t rc) {
  fprintf(stderr, "%s: %s: %s\n", pf_program, what, dds_strretcode(rc));
  exit(1);
}

void pf_usage_error(const char* usage, const char* message) {
  fprintf(stderr, "%s: %s\nusage: %s %s\n", pf_program, message, pf_program, usage);
  exit(2);
}

long pf_parse_long(const char* usage, const char* option, const char* text, long lo, long hi) {
  char* end = NULL;
  errno = 0;
  const long v = strtol(text, &end, 10);
  if (errno != 0 || end == text || *end != '\0' || v < lo || v > hi) {
    char message[256];
    snprintf(message, sizeof message, "%s '%s': expected an integer in [%ld, %ld]", option, text,
             lo, hi);
    pf_usage_error(usage, message);
  }
  return v;
}

double pf_parse_double(const char* usage, const char* option, const char* text, double lo,
                       double hi) {
  char* end = NULL;
  errno = 0;
  const double v = strtod(text, &end);
  if (errno != 0 || end == text || *end != '\0' || !isfinite(v) || v < lo || v > hi) {
    char message[256];
    snprintf(message, sizeof message, "%s '%s': expected a number in [%g, %g]", option, text, lo,
             hi);
    pf_usage_error(usage, message);
  }
  return v;
}

char* pf_topic_name(const char* prefix, const char* name) {
  const size_t lp = strlen(prefix);
  const size_t ln = strlen(name);
  char* out = malloc(lp + ln + 2);
  if (out == NULL) pf_die("malloc", DDS_RETCODE_OUT_OF_RESOURCES);
  if (lp == 0) {
    memcpy(out, name, ln + 1);
  } else if (prefix[lp - 1] == '/') {
    memcpy(out, prefix, lp);
    memcpy(out + lp, name, ln + 1);
  } else {
    memcpy(out, prefix, lp);
    out[lp] = '/';
    memcpy(out + lp + 1, name, ln + 1);
  }
  return out;
}

dds_entity_t pf_participant(long domain) {
  const dds_entity_t p = dds_create_participant((dds_domainid_t)domain, NULL, NULL);
  if (p < 0) pf_die("dds_create_participant", p);
  return p;
}

dds_qos_t* pf_topic_qos(int32_t depth) {
  dds_qos_t* qos = dds_create_qos();
  dds_qset_reliability(qos, DDS_RELIABILITY_RELIABLE, DDS_SECS(5));
  dds_qset_durability(qos, DDS_DURABILITY_TRANSIENT_LOCAL);
  if (depth > 0) {
    dds_qset_history(qos, DDS_HISTORY_KEEP_LAST, depth);
  } else {
    dds_qset_history(qos, DDS_HISTORY_KEEP_ALL, 0);
  }
  const dds_data_representation_id_t xcdr1 = DDS_DATA_REPRESENTATION_XCDR1;
  dds_qset_data_representation(qos, 1, &xcdr1);
  return qos;
}

int32_t pf_wait_matched(dds_entity_t entity, int is_reader, int32_t count, double timeout_s) {
  const dds_time_t deadline = dds_time() + (dds_time_t)(timeout_s * 1e9);
  for (;;) {
    int32_t current = 0;
    if (is_reader) {
      dds_subscription_matched_status_t s;
      const dds_return_t rc = dds_get_subscription_matched_status(entity, &s);
      if (rc < 0) pf_die("dds_get_subscription_matched_status", rc);
      current = (int32_t)s.current_count;
    } else {
      dds_publication_matched_status_t s;
      const dds_return_t rc = dds_get_publication_matched_status(entity, &s);
      if (rc < 0) pf_die("dds_get_publication_matched_status", rc);
      current = (int32_t)s.current_count;
    }
    if (current >= count || dds_time() >= deadline) return current;
    dds_sleepfor(DDS_MSECS(20));
  }
}

void pf_put_hex_double(FILE* out, double x) {
  uint64_t bits;
  memcpy(&bits, &x, sizeof bits);
  fprintf(out, "\"%016llx\"", (unsigned long long)bits);
}

void pf_put_json_string(FILE* out, const char* s, size_t max) {
  fputc('"', out);
  for (size_t i = 0; i < max && s[i] != '\0'; ++i) {
    const unsigned char c = (unsigned char)s[i];
    if (c == '"' || c == '\\') {
      fprintf(out, "\\%c", c);
    } else if (c < 0x20 || c >= 0x7f) {
      fprintf(out, "\\u%04x", c); /* bytes, not UTF-8: the ids are ASCII */
    } else {
      fputc(c, out);
    }
  }
  fputc('"', out);
}
