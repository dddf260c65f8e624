/* powerflex-cyclone-models: a foreign DDS client of the powerflex service, on Debian's Cyclone
 * DDS 0.10 C API and the idlc-generated C types of idl/powerflex.idl (unchanged). It
 * subscribes to one job's topics "<prefix>/model", "<prefix>/job" and "<prefix>/job_progress"
 * with the QoS of the project's readers (RELIABLE, TRANSIENT_LOCAL, KEEP_ALL, XCDR1), so it gets the models both live and as a late joiner, and writes one JSON line per
 * sample of that job: every double as the 16 hex digits of its IEEE-754 bits, so that
 * tests/interop/compare_models.py compares them bit for bit with the coordinator's files.
 *
 *   powerflex-cyclone-models --domain D --prefix P --job ID --models M --out FILE
 *                            [--timeout S]
 * Exits 0 once it holds models of M distinct steps and the job's JobSpec, 3 when --timeout
 * (default 120 s) passes first, 1 on a DDS error, 2 on a usage error. The Cyclone
 * configuration (network interface, tracing) comes from CYCLONEDDS_URI. */
#include <getopt.h>
#include <inttypes.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>

#include "cyclone_common.h"
#include "powerflex.h"

static const char kUsage[] = "--domain D --prefix P --job ID --models M --out FILE [--timeout S]";

enum { kMaxSteps = 1000000, kBatch = 16 };

static volatile sig_atomic_t g_stop = 0;
static void on_signal(int sig) {
  (void)sig;
  g_stop = 1;
}

static void put_doubles(FILE* out, const double* v, uint32_t n) {
  fputc('[', out);
  for (uint32_t i = 0; i < n; ++i) {
    if (i > 0) fputc(',', out);
    pf_put_hex_double(out, v[i]);
  }
  fputc(']', out);
}

static void put_model(FILE* out, const powerflex_msg_ModelMsg* m) {
  fputs("{\"topic\":\"model\",\"job_id\":", out);
  pf_put_json_string(out, m->job_id, sizeof m->job_id);
  fprintf(out, ",\"step\":%" PRId32 ",\"version\":%" PRIu64 ",\"config_digest\":", m->step,
          m->version);
  pf_put_json_string(out, m->config_digest, sizeof m->config_digest);
  fprintf(out, ",\"mode\":%u,\"layer_sizes\":[", (unsigned)m->mode);
  for (uint32_t i = 0; i < m->layer_sizes._length; ++i) {
    fprintf(out, "%s%" PRId32, i > 0 ? "," : "", m->layer_sizes._buffer[i]);
  }
  fputs("],\"params\":", out);
  put_doubles(out, m->params._buffer, m->params._length);
  fputs(",\"input_offset\":", out);
  put_doubles(out, m->input_offset._buffer, m->input_offset._length);
  fputs(",\"input_scale\":", out);
  put_doubles(out, m->input_scale._buffer, m->input_scale._length);
  fputs(",\"output_offset\":", out);
  pf_put_hex_double(out, m->output_offset);
  fputs(",\"output_scale\":", out);
  pf_put_hex_double(out, m->output_scale);
  fprintf(out,
          ",\"clamp_nonnegative\":%s,\"log_scale_g\":", m->clamp_nonnegative ? "true" : "false");
  pf_put_hex_double(out, m->log_scale_g);
  fprintf(out, ",\"fit_iterations\":%" PRId32 ",\"fit_termination\":", m->fit_iterations);
  pf_put_json_string(out, m->fit_termination, sizeof m->fit_termination);
  fputs(",\"fit_train_rmse\":", out);
  pf_put_hex_double(out, m->fit_train_rmse);
  fputs(",\"fit_holdout_rmse\":", out);
  pf_put_hex_double(out, m->fit_holdout_rmse);
  fputs(",\"fit_effective_params\":", out);
  pf_put_hex_double(out, m->fit_effective_params);
  fputs(",\"fit_alpha\":", out);
  pf_put_hex_double(out, m->fit_alpha);
  fputs(",\"fit_beta\":", out);
  pf_put_hex_double(out, m->fit_beta);
  fprintf(out, ",\"steps_total\":%" PRId32 "}\n", m->steps_total);
}

static void put_job(FILE* out, const powerflex_msg_JobSpec* j) {
  fputs("{\"topic\":\"job\",\"job_id\":", out);
  pf_put_json_string(out, j->job_id, sizeof j->job_id);
  fprintf(out, ",\"epoch\":%" PRIu64 ",\"config_digest\":", j->epoch);
  pf_put_json_string(out, j->config_digest, sizeof j->config_digest);
  fputs(",\"cycle_digest\":", out);
  pf_put_json_string(out, j->cycle_digest, sizeof j->cycle_digest);
  fputs(",\"cycle_name\":", out);
  pf_put_json_string(out, j->cycle_name, sizeof j->cycle_name);
  fprintf(out,
          ",\"config_bytes\":%zu,\"cycle_speeds\":%" PRIu32 ",\"map_points\":%" PRIu32
          ",\"mode\":%u,\"steps\":%" PRId32 "}\n",
          (size_t)j->config_toml._length, j->cycle_speeds_mps._length,
          j->map_fuel_g_s._length, (unsigned)j->mode, j->steps);
}

static void put_progress(FILE* out, const powerflex_msg_JobProgressMsg* p) {
  fputs("{\"topic\":\"job_progress\",\"job_id\":", out);
  pf_put_json_string(out, p->job_id, sizeof p->job_id);
  fprintf(out,
          ",\"step\":%" PRId32 ",\"steps_total\":%" PRId32 ",\"tasks_done\":%" PRIu64
          ",\"tasks_total\":%" PRIu64 ",\"state\":",
          p->step, p->steps_total, p->tasks_done, p->tasks_total);
  pf_put_json_string(out, p->state, sizeof p->state);
  fputs("}\n", out);
}

int main(int argc, char** argv) {
  pf_program = "powerflex-cyclone-models";
  long domain = -1;
  long models = -1;
  double timeout_s = 120.0;
  const char* prefix = NULL;
  const char* job = NULL;
  const char* out_path = NULL;
  static const struct option kOptions[] = {{"domain", required_argument, NULL, 'd'},
                                           {"prefix", required_argument, NULL, 'p'},
                                           {"job", required_argument, NULL, 'j'},
                                           {"models", required_argument, NULL, 'm'},
                                           {"out", required_argument, NULL, 'o'},
                                           {"timeout", required_argument, NULL, 't'},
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
      case 'm':
        models = pf_parse_long(kUsage, "--models", optarg, 1, kMaxSteps);
        break;
      case 'o':
        out_path = optarg;
        break;
      case 't':
        timeout_s = pf_parse_double(kUsage, "--timeout", optarg, 0.1, 86400.0);
        break;
      default:
        pf_usage_error(kUsage, "unknown option");
    }
  }
  if (optind != argc) pf_usage_error(kUsage, "unexpected argument");
  if (domain < 0 || prefix == NULL || job == NULL || models < 0 || out_path == NULL) {
    pf_usage_error(kUsage, "--domain, --prefix, --job, --models and --out are required");
  }
  FILE* out = fopen(out_path, "w");
  if (out == NULL) {
    fprintf(stderr, "%s: cannot open %s for writing\n", pf_program, out_path);
    return 1;
  }
  signal(SIGINT, on_signal);
  signal(SIGTERM, on_signal);

  const dds_entity_t participant = pf_participant(domain);
  struct {
    const char* name;
    const dds_topic_descriptor_t* desc;
    dds_entity_t reader;
  } topics[] = {{"model", &powerflex_msg_ModelMsg_desc, 0},
                {"job", &powerflex_msg_JobSpec_desc, 0},
                {"job_progress", &powerflex_msg_JobProgressMsg_desc, 0}};
  enum { kModel, kJob, kProgress, kTopics };
  dds_qos_t* qos = pf_topic_qos(0); /* KEEP_ALL, as powerflex_models_reader: the topic has no key */
  const dds_entity_t waitset = dds_create_waitset(participant);
  if (waitset < 0) pf_die("dds_create_waitset", waitset);
  for (int t = 0; t < kTopics; ++t) {
    char* name = pf_topic_name(prefix, topics[t].name);
    const dds_entity_t topic = dds_create_topic(participant, topics[t].desc, name, NULL, NULL);
    if (topic < 0) pf_die(name, topic);
    topics[t].reader = dds_create_reader(participant, topic, qos, NULL);
    if (topics[t].reader < 0) pf_die("dds_create_reader", topics[t].reader);
    const dds_entity_t cond = dds_create_readcondition(topics[t].reader, DDS_ANY_STATE);
    if (cond < 0) pf_die("dds_create_readcondition", cond);
    const dds_return_t rc = dds_waitset_attach(waitset, cond, t);
    if (rc < 0) pf_die("dds_waitset_attach", rc);
    free(name);
  }
  dds_delete_qos(qos);

  unsigned char* seen = calloc(kMaxSteps, 1);
  if (seen == NULL) pf_die("calloc", DDS_RETCODE_OUT_OF_RESOURCES);
  long distinct = 0;
  long samples[kTopics] = {0, 0, 0};
  const dds_time_t deadline = dds_time() + (dds_time_t)(timeout_s * 1e9);
  int status = 3;
  while (!g_stop) {
    if (distinct >= models && samples[kJob] > 0) {
      status = 0;
      break;
    }
    const dds_time_t now = dds_time();
    if (now >= deadline) break;
    const dds_duration_t slice = deadline - now < DDS_MSECS(200) ? deadline - now : DDS_MSECS(200);
    const dds_return_t n = dds_waitset_wait(waitset, NULL, 0, slice);
    if (n < 0) pf_die("dds_waitset_wait", n);
    for (int t = 0; t < kTopics; ++t) {
      void* buf[kBatch] = {NULL};
      dds_sample_info_t info[kBatch];
      const dds_return_t got = dds_take(topics[t].reader, buf, info, kBatch, kBatch);
      if (got < 0) pf_die("dds_take", got);
      for (dds_return_t i = 0; i < got; ++i) {
        if (!info[i].valid_data) continue;
        if (t == kModel) {
          const powerflex_msg_ModelMsg* m = buf[i];
          if (strcmp(m->job_id, job) != 0) continue;
          put_model(out, m);
          if (m->step >= 0 && m->step < kMaxSteps && !seen[m->step]) {
            seen[m->step] = 1;
            ++distinct;
          }
        } else if (t == kJob) {
          const powerflex_msg_JobSpec* j = buf[i];
          if (strcmp(j->job_id, job) != 0) continue;
          put_job(out, j);
        } else {
          const powerflex_msg_JobProgressMsg* p = buf[i];
          if (strcmp(p->job_id, job) != 0) continue;
          put_progress(out, p);
        }
        ++samples[t];
      }
      if (got > 0) {
        const dds_return_t rc = dds_return_loan(topics[t].reader, buf, got);
        if (rc < 0) pf_die("dds_return_loan", rc);
      }
    }
    fflush(out);
  }
  fclose(out);
  fprintf(stderr,
          "%s: job %s: %ld model samples (%ld distinct steps of %ld), %ld job, %ld job_progress"
          "%s\n",
          pf_program, job, samples[kModel], distinct, models, samples[kJob], samples[kProgress],
          status == 0 ? "" : (g_stop ? "; stopped" : "; timed out"));
  free(seen);
  const dds_return_t rc = dds_delete(participant);
  if (rc < 0) pf_die("dds_delete", rc);
  return g_stop && status != 0 ? 3 : status;
}
