/* Shared by the two Cyclone DDS programs of tests/interop: a participant on the powerflex
 * domain, the topic names, the QoS of the project's keyed topics (deploy/qos/
 * powerflex_profiles.xml) and XCDR1, errors that name the call that failed. Plain C on
 * Debian's Cyclone DDS 0.10 C API (libddsc). */
#ifndef POWERFLEX_TESTS_INTEROP_CYCLONE_COMMON_H
#define POWERFLEX_TESTS_INTEROP_CYCLONE_COMMON_H

#include <dds/dds.h>
#include <stdint.h>
#include <stdio.h>

/* Exits with status 1 after printing "<program>: <what>: <dds_strretcode(rc)>". */
void pf_die(const char* what, dds_return_t rc);
/* Exits with status 2 (usage) after printing the message and the usage line. */
void pf_usage_error(const char* usage, const char* message);
/* The program name for messages (set once by main). */
extern const char* pf_program;

/* Parses a decimal integer in [lo, hi] or exits with a usage error naming the option. */
long pf_parse_long(const char* usage, const char* option, const char* text, long lo, long hi);
/* Parses a finite double in [lo, hi] or exits with a usage error naming the option. */
double pf_parse_double(const char* usage, const char* option, const char* text, double lo,
                       double hi);

/* "<prefix>/<name>" as idl::TopicName builds it: a trailing '/' of the prefix is not doubled,
 * an empty prefix gives `name`. The caller frees the result. */
char* pf_topic_name(const char* prefix, const char* name);

/* A participant on `domain` (0..232); the Cyclone configuration comes from CYCLONEDDS_URI. */
dds_entity_t pf_participant(long domain);

/* A new QoS of the project's model, reach and job topics: RELIABLE (max blocking 5 s),
 * TRANSIENT_LOCAL, KEEP_LAST `depth` (KEEP_ALL if depth <= 0), data representation XCDR1 only (Fast DDS 2.9.1
 * neither sends nor accepts XCDR2). The caller deletes it (dds_delete_qos). */
dds_qos_t* pf_topic_qos(int32_t depth);

/* Waits until `entity` (a reader or writer) has matched at least `count` remote endpoints or
 * `timeout_s` passes; returns the number matched. */
int32_t pf_wait_matched(dds_entity_t entity, int is_reader, int32_t count, double timeout_s);

/* Writes `x` as the 16 lowercase hex digits of its IEEE-754 bits, most significant first
 * (Python: struct.pack(">d", x).hex()). */
void pf_put_hex_double(FILE* out, double x);
/* Writes `s` (at most `max` bytes, stopping at a NUL) as a JSON string. */
void pf_put_json_string(FILE* out, const char* s, size_t max);

#endif
