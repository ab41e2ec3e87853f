// robot.c - a robot client written from the wire contract alone (idl/lit.idl and docs/serving.md, "Writing a
// client in any language"): Cyclone DDS's C API and the C types idlc generates from lit.idl, no lit-serve code.
//
//   CYCLONEDDS_URI=file://$PWD/configs/qos/cyclone_loopback.xml lit-c-robot --domain 0 [--model NAME] [--requests N]
//
// It reads the server's metadata (transient-local: it is there as soon as the reader matches), proves both
// directions of the policy topics with a ping, then sends N requests whose cameras carry a fixed test pattern
// (robot_pattern below) and prints one JSON line per reply, matched on (requester, client_id, request_id).
#include "lit.h"

#include <dds/dds.h>

#include <inttypes.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

// the bytes of camera `cam`, row y, column x, channel c: a test can rebuild the observation and its chunk
static uint8_t robot_pattern(uint32_t cam, uint32_t y, uint32_t x, uint32_t c) {
    return (uint8_t)((cam * 97u + y * 7u + x * 3u + c * 41u) & 0xffu);
}

// the QoS the contract gives each topic (docs/serving.md): reliable keep-last 256 for requests and replies,
// reliable transient-local keep-last 1 for metadata
static dds_qos_t* topic_qos(bool transient_local, int32_t depth) {
    dds_qos_t* q = dds_create_qos();
    dds_qset_reliability(q, DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
    dds_qset_durability(q, transient_local ? DDS_DURABILITY_TRANSIENT_LOCAL : DDS_DURABILITY_VOLATILE);
    dds_qset_history(q, DDS_HISTORY_KEEP_LAST, depth);
    return q;
}

static int64_t now_ms(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (int64_t)t.tv_sec * 1000 + t.tv_nsec / 1000000;
}

static void fail(const char* what, dds_return_t rc) {
    fprintf(stderr, "lit-c-robot: %s: %s\n", what, rc < 0 ? dds_strretcode(rc) : "timed out");
    exit(1);
}

// takes the reply to (client_id, id) from our request writer within timeout_ms into *out (the caller frees it with
// lit_msg_Reply_free); other clients' replies (every client's reader sees them all, and another client may share
// our client_id) are dropped
static bool wait_reply(dds_entity_t reader, const dds_guid_t* writer, const char* client_id, uint64_t id, int timeout_ms,
                       lit_msg_Reply* out) {
    const int64_t end = now_ms() + timeout_ms;
    while (now_ms() < end) {
        memset(out, 0, sizeof *out);
        void* samples[1] = {out};  // our own sample: take fills it, its contents are ours to free
        dds_sample_info_t info;
        const dds_return_t n = dds_take(reader, samples, &info, 1, 1);
        if (n < 0) fail("take reply", n);
        if (n == 0) {
            usleep(1000);
            continue;
        }
        if (info.valid_data && memcmp(out->requester, writer->v, sizeof writer->v) == 0 &&
            strcmp(out->client_id, client_id) == 0 && out->request_id == id)
            return true;
        lit_msg_Reply_free(out, DDS_FREE_CONTENTS);
    }
    return false;
}

int main(int argc, char** argv) {
    uint32_t domain = 0;
    int requests = 3;
    const char* model_name = "";
    const char* instruction = "put the red cube in the bowl";
    for (int i = 1; i + 1 < argc; i += 2) {
        if (!strcmp(argv[i], "--domain")) domain = (uint32_t)atoi(argv[i + 1]);
        else if (!strcmp(argv[i], "--model")) model_name = argv[i + 1];
        else if (!strcmp(argv[i], "--requests")) requests = atoi(argv[i + 1]);
        else if (!strcmp(argv[i], "--instruction")) instruction = argv[i + 1];
        else {
            fprintf(stderr, "usage: lit-c-robot [--domain N] [--model NAME] [--requests N] [--instruction TEXT]\n");
            return 2;
        }
    }
    char client_id[64];
    snprintf(client_id, sizeof client_id, "c-robot-%d", (int)getpid());

    const dds_entity_t p = dds_create_participant(domain, NULL, NULL);
    if (p < 0) fail("participant", p);
    const dds_entity_t meta_topic = dds_create_topic(p, &lit_msg_Metadata_desc, "lit/metadata", NULL, NULL);
    const dds_entity_t rq_topic = dds_create_topic(p, &lit_msg_Request_desc, "rq/lit/policyRequest", NULL, NULL);
    const dds_entity_t rr_topic = dds_create_topic(p, &lit_msg_Reply_desc, "rr/lit/policyReply", NULL, NULL);
    if (meta_topic < 0 || rq_topic < 0 || rr_topic < 0) fail("topics", meta_topic < 0 ? meta_topic : rq_topic < 0 ? rq_topic : rr_topic);
    dds_qos_t* meta_qos = topic_qos(true, 1);
    dds_qos_t* policy_qos = topic_qos(false, 256);
    const dds_entity_t meta = dds_create_reader(p, meta_topic, meta_qos, NULL);
    const dds_entity_t writer = dds_create_writer(p, rq_topic, policy_qos, NULL);
    const dds_entity_t replies = dds_create_reader(p, rr_topic, policy_qos, NULL);
    dds_delete_qos(meta_qos);
    dds_delete_qos(policy_qos);
    if (meta < 0 || writer < 0 || replies < 0) fail("readers and writers", meta < 0 ? meta : writer < 0 ? writer : replies);

    // 1. what the model wants: its cameras, image side and state length (from the first server's metadata)
    lit_msg_ModelInfo info = {0};
    char server_id[256] = "";
    for (const int64_t end = now_ms() + 20000; !server_id[0];) {
        if (now_ms() > end) fail("no server's metadata within 20 s", 0);
        void* samples[1] = {NULL};
        dds_sample_info_t si;
        const dds_return_t n = dds_take(meta, samples, &si, 1, 1);
        if (n < 0) fail("take metadata", n);
        if (n == 0) {
            usleep(10000);
            continue;
        }
        const lit_msg_Metadata* m = samples[0];
        const char* want = model_name[0] ? model_name : (si.valid_data ? m->default_model : "");
        for (uint32_t k = 0; si.valid_data && k < m->models._length; ++k)
            if (!strcmp(m->models._buffer[k].name, want)) {
                info = m->models._buffer[k];
                info.name = strdup(info.name);
                info.version = NULL;
                const uint32_t nc = info.cameras._length;
                char** cams = calloc(nc, sizeof *cams);
                for (uint32_t c = 0; c < nc; ++c) cams[c] = strdup(m->models._buffer[k].cameras._buffer[c]);
                info.cameras._buffer = cams;
                info.cameras._release = false;
                snprintf(server_id, sizeof server_id, "%s", m->server_id);
            }
        dds_return_loan(meta, samples, n);
    }
    fprintf(stderr, "lit-c-robot: server %s, model %s: %u cameras %ux%u, state %u, chunk %ux%u\n", server_id, info.name,
            info.cameras._length, info.image_size, info.image_size, info.state_dim, info.horizon, info.action_dim);

    // 2. a ping (no images, no state, no instruction) until the server answers: both directions are matched.
    // Replies name the GUID of the writer that sent the request (the server reads it from the sample info).
    dds_guid_t writer_guid;
    const dds_return_t guid_rc = dds_get_guid(writer, &writer_guid);
    if (guid_rc < 0) fail("get the request writer's GUID", guid_rc);
    uint64_t next_id = 1;
    lit_msg_Reply reply;
    for (int tries = 0;; ++tries) {
        if (tries == 200) fail("no answer to a ping within 20 s", 0);
        lit_msg_Request ping = {.client_id = client_id, .request_id = next_id, .server_id = server_id, .model = "",
                                .instruction = ""};
        const dds_return_t rc = dds_write(writer, &ping);
        if (rc < 0) fail("write ping", rc);
        if (wait_reply(replies, &writer_guid, client_id, next_id++, 100, &reply)) {
            lit_msg_Reply_free(&reply, DDS_FREE_CONTENTS);
            break;
        }
    }

    // 3. requests: raw RGB8 cameras in the model's order, the state, the instruction, a seed per request
    const uint32_t side = info.image_size, nc = info.cameras._length;
    lit_msg_Image* images = calloc(nc, sizeof *images);
    for (uint32_t c = 0; c < nc; ++c) {
        images[c].camera = info.cameras._buffer[c];
        images[c].encoding = lit_msg_RAW_RGB8;
        images[c].width = images[c].height = side;
        images[c].data._length = images[c].data._maximum = side * side * 3;
        images[c].data._buffer = malloc(side * side * 3);
        for (uint32_t y = 0; y < side; ++y)
            for (uint32_t x = 0; x < side; ++x)
                for (uint32_t ch = 0; ch < 3; ++ch) images[c].data._buffer[(y * side + x) * 3 + ch] = robot_pattern(c, y, x, ch);
    }
    float* state = calloc(info.state_dim, sizeof *state);
    int failures = 0;
    for (int i = 0; i < requests; ++i) {
        for (uint32_t j = 0; j < info.state_dim; ++j) state[j] = 0.05f * (float)j - 0.1f * (float)i;
        const uint64_t id = next_id++;
        lit_msg_Request rq = {.client_id = client_id, .request_id = id, .server_id = server_id, .model = info.name,
                              .images = {._maximum = nc, ._length = nc, ._buffer = images, ._release = false},
                              .state = {._maximum = info.state_dim, ._length = info.state_dim, ._buffer = state, ._release = false},
                              .instruction = (char*)instruction, .deadline_ns = 0, .seed = 1000 + (uint64_t)i};
        const dds_return_t rc = dds_write(writer, &rq);
        if (rc < 0) fail("write request", rc);
        if (!wait_reply(replies, &writer_guid, client_id, id, 10000, &reply)) fail("no reply within 10 s", 0);
        printf("{\"request\": %d, \"status\": %d, \"message\": \"%s\", \"version\": \"%s\", \"horizon\": %u, "
               "\"action_dim\": %u, \"batch_size\": %u, \"actions\": [",
               i, (int)reply.status, reply.message, reply.version, reply.horizon, reply.action_dim, reply.timings.batch_size);
        for (uint32_t k = 0; k < reply.actions._length; ++k) printf("%s%.9g", k ? ", " : "", reply.actions._buffer[k]);
        printf("]}\n");
        failures += reply.status != lit_msg_OK;
        lit_msg_Reply_free(&reply, DDS_FREE_CONTENTS);
    }
    fflush(stdout);
    for (uint32_t c = 0; c < nc; ++c) {
        free(images[c].data._buffer);
        free(info.cameras._buffer[c]);
    }
    free(images);
    free(info.cameras._buffer);
    free(info.name);
    free(state);
    dds_delete(p);
    return failures ? 1 : 0;
}
