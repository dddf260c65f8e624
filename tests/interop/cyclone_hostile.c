/* powerflex-cyclone-hostile: a hostile participant of another DDS implementation (Debian's
 * Cyclone DDS 0.10, C API, idlc-generated types of idl/powerflex.idl) that publishes, until
 * stopped, bad samples of one job on "<prefix>/model", "<prefix>/job" and "<prefix>/reach"
 * with the QoS of the project's writers (RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1 (no key),
 * XCDR1), so late joiners get them too:
 *   - typed samples that deserialize but fail powerflex's validation, each one field away
 *     from plausible (a NaN parameter, a parameter count that does not match the layers, a
 *     layer wider than Limits, a mode of 7; a config that is not TOML, a config above
 *     Limits.max_config_bytes, a NaN speed; a layer whose sequences do not match nx * nv, a
 *     grid above Limits.max_cells, a NaN origin);
 *   - oversized typed samples, every --big-every rounds (default 4): a model with --big-bytes
 *     (default 2 MiB) of parameters, a job with that much config text, a reach layer with
 *     that many bytes of bounds, and the config above the limit (1 MiB + 1 bytes);
 *   - raw samples (tests/interop/raw.idl under the powerflex type names) whose CDR is not a
 *     valid sample at all: a string length of 4 GB, a truncated payload, seeded random bytes.
 * None of them is a valid message: forging valid ones is what DDS Security prevents
 * (deploy/security), not validation.
 *
 *   powerflex-cyclone-hostile --domain D --prefix P --job ID --steps N --mode 0|1
 *       [--config-digest HEX] [--period S] [--big-bytes B] [--big-every R] [--stats FILE]
 * With the job's N, mode and config digest (and epochs above any real one), each sample gets
 * past the receivers' first checks to the defect it carries.
 * Every round writes each kind once (a round every --period seconds, default 0.5). Prints
 * "sent <count> x <kind>" and "matched <count> readers: <writer>" lines when stopped by
 * SIGINT/SIGTERM, and rewrites --stats FILE with them after every round. Exit 0, 1 on a DDS error,
 * 2 on a usage error. */
#include <getopt.h>
#include <math.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>

#include "cyclone_common.h"
#include "powerflex.h"
#include "raw.h"

static const char kUsage[] =
    "--domain D --prefix P --job ID --steps N --mode 0|1 [--config-digest HEX] [--period S] "
    "[--big-bytes B] [--big-every R] [--stats FILE]";

static volatile sig_atomic_t g_stop = 0;
static void on_signal(int sig) {
  (void)sig;
  g_stop = 1;
}

/* The kinds of bad samples, in the order they are sent; counts of successful writes. */
enum Kind {
  kModelNaN,
  kModelCount,
  kModelWidth,
  kModelMode,
  kModelBig,
  kJobNotToml,
  kJobConfigBig,
  kJobNaNSpeed,
  kJobBig,
  kReachSizes,
  kReachCells,
  kReachNaN,
  kReachBig,
  kRawModelLength,
  kRawModelTruncated,
  kRawModelRandom,
  kRawJobLength,
  kRawJobTruncated,
  kRawJobRandom,
  kRawReachLength,
  kRawReachTruncated,
  kRawReachRandom,
  kKinds
};
static const char* const kKindNames[kKinds] = {"model NaN parameter",     "model parameter count",
                                               "model layer width",       "model mode",
                                               "model oversized",         "job config not TOML",
                                               "job config above limit",  "job NaN speed",
                                               "job oversized",           "reach sizes",
                                               "reach cells above limit", "reach NaN origin",
                                               "reach oversized",         "raw model string length",
                                               "raw model truncated",     "raw model random",
                                               "raw job string length",   "raw job truncated",
                                               "raw job random",          "raw reach string length",
                                               "raw reach truncated",     "raw reach random"};
static long g_sent[kKinds];
static long g_refused[kKinds];
/* The writers, for their match counts: typed model, job, reach, then raw model, job, reach. */
static dds_entity_t g_writers[6];
static const char* const kWriterNames[6] = {"model",     "job",     "reach",
                                            "raw model", "raw job", "raw reach"};

/* "sent N x KIND" per kind, then "matched N readers: WRITER" per writer (readers matched
 * since it started: the raw writers' prove that powerflex's readers took their type name). */
static void print_stats(FILE* out) {
  for (int k = 0; k < kKinds; ++k) fprintf(out, "sent %ld x %s\n", g_sent[k], kKindNames[k]);
  for (int k = 0; k < kKinds; ++k) {
    if (g_refused[k] > 0) fprintf(out, "refused %ld x %s\n", g_refused[k], kKindNames[k]);
  }
  for (int w = 0; w < 6; ++w) {
    dds_publication_matched_status_t st;
    if (g_writers[w] > 0 && dds_get_publication_matched_status(g_writers[w], &st) == 0) {
      fprintf(out, "matched %u readers: %s\n", (unsigned)st.total_count, kWriterNames[w]);
    }
  }
}

static void write_stats(const char* path) {
  if (path == NULL) return;
  FILE* f = fopen(path, "w");
  if (f == NULL) return;
  print_stats(f);
  fclose(f);
}

/* One write; a timeout (a reader that does not acknowledge) is not fatal, it is not counted. */
/* A sample that Cyclone refuses to serialize (a sequence or string above its IDL bound, once
 * the IDL bounds it) is counted as refused, not sent. */
static void put(dds_entity_t writer, const void* sample, enum Kind kind) {
  const dds_return_t rc = dds_write(writer, sample);
  if (rc == DDS_RETCODE_OK) {
    ++g_sent[kind];
  } else if (rc == DDS_RETCODE_BAD_PARAMETER || rc == DDS_RETCODE_ERROR) {
    ++g_refused[kind];
  } else if (rc != DDS_RETCODE_TIMEOUT) {
    pf_die(kKindNames[kind], rc);
  }
}

static dds_entity_t make_writer(dds_entity_t participant, const dds_topic_descriptor_t* desc,
                                const char* prefix, const char* name, const dds_qos_t* qos) {
  char* topic_name = pf_topic_name(prefix, name);
  const dds_entity_t topic = dds_create_topic(participant, desc, topic_name, NULL, NULL);
  if (topic < 0) pf_die(topic_name, topic);
  const dds_entity_t w = dds_create_writer(participant, topic, qos, NULL);
  if (w < 0) pf_die("dds_create_writer", w);
  free(topic_name);
  return w;
}

/* xorshift64*: the random bytes of the raw samples, the same every run. */
static uint64_t g_rng = 0x9e3779b97f4a7c15ull;
static uint8_t next_byte(void) {
  g_rng ^= g_rng >> 12;
  g_rng ^= g_rng << 25;
  g_rng ^= g_rng >> 27;
  return (uint8_t)((g_rng * 0x2545f4914f6cdd1dull) >> 56);
}

/* JobSpec.config_toml is a bounded sequence of char (idl/powerflex.idl), not a string. */
static void set_text(dds_sequence_char* seq, const char* text) {
  seq->_buffer = (char*)text;
  seq->_length = (uint32_t)strlen(text);
  seq->_maximum = seq->_length;
  seq->_release = false;
}

static void set_doubles(dds_sequence_double* s, double* buf, uint32_t n) {
  s->_maximum = n;
  s->_length = n;
  s->_buffer = buf;
  s->_release = false;
}

int main(int argc, char** argv) {
  pf_program = "powerflex-cyclone-hostile";
  long domain = -1;
  long steps = -1;
  long mode = -1;
  long big_bytes = 2L << 20;
  long big_every = 4;
  double period_s = 0.5;
  const char* prefix = NULL;
  const char* job = NULL;
  const char* stats = NULL;
  const char* config_digest = "aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa";
  static const struct option kOptions[] = {{"domain", required_argument, NULL, 'd'},
                                           {"prefix", required_argument, NULL, 'p'},
                                           {"job", required_argument, NULL, 'j'},
                                           {"steps", required_argument, NULL, 'n'},
                                           {"mode", required_argument, NULL, 'm'},
                                           {"period", required_argument, NULL, 't'},
                                           {"big-bytes", required_argument, NULL, 'b'},
                                           {"big-every", required_argument, NULL, 'e'},
                                           {"stats", required_argument, NULL, 's'},
                                           {"config-digest", required_argument, NULL, 'c'},
                                           {NULL, 0, NULL, 0}};
  int c;
  while ((c = getopt_long(argc, argv, "", kOptions, NULL)) != -1) {
    switch (c) {
      case 'd':
        domain = pf_parse_long(kUsage, "--domain", optarg, 0, 232);
        break;
      case 'p':
        prefix = optarg;
        break;
      case 'j':
        job = optarg;
        break;
      case 'n':
        steps = pf_parse_long(kUsage, "--steps", optarg, 1, 1000000);
        break;
      case 'm':
        mode = pf_parse_long(kUsage, "--mode", optarg, 0, 1);
        break;
      case 't':
        period_s = pf_parse_double(kUsage, "--period", optarg, 0.001, 3600.0);
        break;
      case 'b':
        big_bytes = pf_parse_long(kUsage, "--big-bytes", optarg, 8, 256L << 20);
        break;
      case 'e':
        big_every = pf_parse_long(kUsage, "--big-every", optarg, 1, 1000000);
        break;
      case 's':
        stats = optarg;
        break;
      case 'c':
        config_digest = optarg;
        break;
      default:
        pf_usage_error(kUsage, "unknown option");
    }
  }
  if (optind != argc) pf_usage_error(kUsage, "unexpected argument");
  if (domain < 0 || prefix == NULL || job == NULL || steps < 0 || mode < 0) {
    pf_usage_error(kUsage, "--domain, --prefix, --job, --steps and --mode are required");
  }
  if (strlen(job) > 64) pf_usage_error(kUsage, "--job: at most 64 characters");
  if (strlen(config_digest) > 64) pf_usage_error(kUsage, "--config-digest: at most 64 characters");
  signal(SIGINT, on_signal);
  signal(SIGTERM, on_signal);

  /* Typed writers in one participant; the raw ones in a second, since one participant cannot
   * hold two topics of one name with different types. */
  const dds_entity_t typed = pf_participant(domain);
  const dds_entity_t rawp = pf_participant(domain);
  dds_qos_t* qos = pf_topic_qos(1);
  const dds_entity_t model_w =
      make_writer(typed, &powerflex_msg_ModelMsg_desc, prefix, "model", qos);
  const dds_entity_t job_w = make_writer(typed, &powerflex_msg_JobSpec_desc, prefix, "job", qos);
  const dds_entity_t reach_w =
      make_writer(typed, &powerflex_msg_ReachLayerMsg_desc, prefix, "reach", qos);
  dds_topic_descriptor_t* raw_desc[3];
  static const char* const kRawTypes[3] = {"powerflex::msg::ModelMsg", "powerflex::msg::JobSpec",
                                           "powerflex::msg::ReachLayerMsg"};
  static const char* const kRawTopics[3] = {"model", "job", "reach"};
  dds_entity_t raw_w[3];
  for (int i = 0; i < 3; ++i) {
    /* The members of a descriptor are const but for the type name: copy, then rename. */
    raw_desc[i] = malloc(sizeof *raw_desc[i]);
    if (raw_desc[i] == NULL) pf_die("malloc", DDS_RETCODE_OUT_OF_RESOURCES);
    memcpy(raw_desc[i], &powerflex_interop_Raw_desc, sizeof *raw_desc[i]);
    raw_desc[i]->m_typename = kRawTypes[i];
    raw_w[i] = make_writer(rawp, raw_desc[i], prefix, kRawTopics[i], qos);
  }
  dds_delete_qos(qos);
  g_writers[0] = model_w;
  g_writers[1] = job_w;
  g_writers[2] = reach_w;
  for (int i = 0; i < 3; ++i) g_writers[3 + i] = raw_w[i];

  const uint32_t inputs = mode == 1 ? 3u : 1u;
  const uint32_t n_params = 4u * (inputs + 1u) + 5u; /* layer_sizes {inputs, 4, 1} */
  const uint32_t big_doubles = (uint32_t)(big_bytes / 8);
  double* big = calloc(big_doubles, sizeof(double));
  float* big_f = calloc(2u * big_doubles, sizeof(float));
  char* big_text = malloc((size_t)big_bytes + 1);
  char* over_text = malloc((1u << 20) + 2);
  if (big == NULL || big_f == NULL || big_text == NULL || over_text == NULL) {
    pf_die("malloc", DDS_RETCODE_OUT_OF_RESOURCES);
  }
  for (uint32_t i = 0; i < big_doubles; ++i) big[i] = 0.25 * i;
  memset(big_text, '#', (size_t)big_bytes); /* TOML comments: parses, but too long */
  big_text[big_bytes] = '\0';
  memset(over_text, '#', (1u << 20) + 1);
  over_text[(1u << 20) + 1] = '\0';

  for (long round = 0; !g_stop; ++round) {
    const int32_t k = (int32_t)(round % steps);
    const int big_round = round % big_every == 0;

    /* ---- model ---- */
    double params[64];
    for (uint32_t i = 0; i < n_params; ++i) params[i] = 0.01 * (i + 1);
    double in_off[3] = {0, 0, 0};
    double in_scale[3] = {1, 1, 1};
    int32_t sizes[3] = {(int32_t)inputs, 4, 1};
    powerflex_msg_ModelMsg m;
    memset(&m, 0, sizeof m);
    strcpy(m.job_id, job);
    m.step = k;
    m.version = 1000000 + (uint64_t)round;
    strcpy(m.config_digest, config_digest);
    m.mode = (uint8_t)mode;
    m.layer_sizes._length = m.layer_sizes._maximum = 3;
    m.layer_sizes._buffer = sizes;
    set_doubles(&m.params, params, n_params);
    set_doubles(&m.input_offset, in_off, inputs);
    set_doubles(&m.input_scale, in_scale, inputs);
    m.output_offset = 0.0;
    m.output_scale = 1.0;
    m.clamp_nonnegative = true;
    m.log_scale_g = 0.0;
    strcpy(m.fit_termination, "converged");
    m.fit_holdout_rmse = NAN;
    m.steps_total = (int32_t)steps;
    params[n_params / 2] = NAN;
    put(model_w, &m, kModelNaN);
    params[n_params / 2] = 0.5;
    m.params._length = n_params - 1;
    put(model_w, &m, kModelCount);
    m.params._length = n_params;
    sizes[1] = 300;
    put(model_w, &m, kModelWidth);
    sizes[1] = 4;
    m.mode = 7;
    put(model_w, &m, kModelMode);
    m.mode = (uint8_t)mode;
    if (big_round) {
      set_doubles(&m.params, big, big_doubles);
      put(model_w, &m, kModelBig);
    }

    /* ---- job ---- */
    double speeds[4] = {0.0, 1.0, 2.0, 3.0};
    /* A small plausible engine map, so that the config is what fails. */
    double map_speed[2] = {100.0, 400.0};
    double map_torque[2] = {0.0, 150.0};
    double map_fuel[4] = {0.2, 1.0, 0.8, 4.0};
    double full_speed[2] = {100.0, 400.0};
    double full_torque[2] = {150.0, 150.0};
    powerflex_msg_JobSpec j;
    memset(&j, 0, sizeof j);
    strcpy(j.job_id, job);
    j.epoch = (1ull << 62) + (uint64_t)round; /* newer than any real epoch */
    set_doubles(&j.map_speed_rad_s, map_speed, 2);
    set_doubles(&j.map_torque_Nm, map_torque, 2);
    set_doubles(&j.map_fuel_g_s, map_fuel, 4);
    set_doubles(&j.full_load_speed_rad_s, full_speed, 2);
    set_doubles(&j.full_load_torque_Nm, full_torque, 2);
    set_text(&j.config_toml, "this is = not [TOML");
    memset(j.config_digest, '0', 64);
    strcpy(j.cycle_name, "hostile");
    set_doubles(&j.cycle_speeds_mps, speeds, 4);
    memset(j.cycle_digest, '0', 64);
    j.mode = (uint8_t)mode;
    j.steps = 3;
    put(job_w, &j, kJobNotToml);
    if (big_round) {
      set_text(&j.config_toml, over_text);
      put(job_w, &j, kJobConfigBig);
    }
    set_text(&j.config_toml, "[vehicle]\n");
    speeds[2] = NAN;
    put(job_w, &j, kJobNaNSpeed);
    speeds[2] = 2.0;
    if (big_round) {
      set_text(&j.config_toml, big_text);
      put(job_w, &j, kJobBig);
    }

    /* ---- reach ---- */
    float lo[4] = {0.4f, 0.4f, 0.4f, 0.4f};
    float hi[4] = {0.6f, 0.6f, 0.6f, 0.6f};
    powerflex_msg_ReachLayerMsg r;
    memset(&r, 0, sizeof r);
    strcpy(r.job_id, job);
    r.step = (int32_t)(round % (steps + 1));
    r.nx = 2;
    r.nv = 2;
    r.dx_lo_m = -1.0;
    r.dv_lo_mps = -1.0;
    r.cell_dx_m = 1.0;
    r.cell_dv_mps = 1.0;
    r.soc_lo._length = r.soc_lo._maximum = 3;
    r.soc_lo._buffer = lo;
    r.soc_hi._length = r.soc_hi._maximum = 4;
    r.soc_hi._buffer = hi;
    put(reach_w, &r, kReachSizes);
    r.soc_lo._length = r.soc_lo._maximum = 0;
    r.soc_hi._length = r.soc_hi._maximum = 0;
    r.nx = 3000;
    r.nv = 2000;
    put(reach_w, &r, kReachCells);
    r.nx = 2;
    r.nv = 2;
    r.soc_lo._length = r.soc_lo._maximum = 4;
    r.soc_hi._length = r.soc_hi._maximum = 4;
    r.dx_lo_m = NAN;
    put(reach_w, &r, kReachNaN);
    r.dx_lo_m = -1.0;
    if (big_round) {
      const uint32_t n = (uint32_t)(big_bytes / 8);
      r.soc_lo._length = r.soc_lo._maximum = n;
      r.soc_lo._buffer = big_f;
      r.soc_hi._length = r.soc_hi._maximum = n;
      r.soc_hi._buffer = big_f + n;
      put(reach_w, &r, kReachBig);
    }

    /* ---- raw: not a sample of the type at all ---- */
    uint8_t bytes[64];
    for (int i = 0; i < 3; ++i) {
      powerflex_interop_Raw raw;
      memset(&raw, 0, sizeof raw);
      raw.head = 0xfffffff0u; /* a first string 4 GB long */
      raw.body._length = raw.body._maximum = 16;
      for (int b = 0; b < 16; ++b) bytes[b] = next_byte();
      raw.body._buffer = bytes;
      put(raw_w[i], &raw, (enum Kind)(kRawModelLength + 3 * i));
      raw.head = 40u; /* a 40-byte string, then nothing: the payload ends */
      raw.body._length = raw.body._maximum = 0;
      put(raw_w[i], &raw, (enum Kind)(kRawModelTruncated + 3 * i));
      raw.head = 4u + (uint32_t)(round % 60);
      raw.body._length = raw.body._maximum = 64;
      for (int b = 0; b < 64; ++b) bytes[b] = next_byte();
      put(raw_w[i], &raw, (enum Kind)(kRawModelRandom + 3 * i));
    }

    write_stats(stats);
    dds_sleepfor((dds_duration_t)(period_s * 1e9));
  }
  print_stats(stdout);
  write_stats(stats);
  free(big);
  free(big_f);
  free(big_text);
  free(over_text);
  const dds_return_t rc = dds_delete(DDS_CYCLONEDDS_HANDLE);
  if (rc < 0) pf_die("dds_delete", rc);
  for (int i = 0; i < 3; ++i) free(raw_desc[i]);
  return 0;
}
