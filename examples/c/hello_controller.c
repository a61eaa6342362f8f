/*
 * hello_controller.c: a robot controller in C on libxtiond_client. Prints the daemon's status,
 * then detections with their label names, and what happens to the daemon (gone, back,
 * restarted); optionally reads and sets a parameter.
 *
 *   cc -std=c11 -Wall hello_controller.c -lxtiond_client -o hello_controller
 *   ./hello_controller [--prefix P] [--root DIR] [--config FILE] [--count N]
 *                      [--silence-ms MS] [--get KEY] [--set KEY=VALUE]
 *
 * (From a source checkout: `cargo build --release -p xtiond-client-c`, then add
 *  -I client/c/include -L target/release -Wl,-rpath,$PWD/target/release.)
 *
 * One line per fact, for people and for tests/e2e/c_client.rs:
 *   status pid=P state=S device=D frames_in=N
 *   det seq=S frame=F objects=N labels_version=V layout=L out=O no_plane=B
 *   obj seq=S track=T label=NAME label_id=I p=P p_unknown=Q pos=X,Y,Z yaw=A box=X0,Y0,Z0,X1,Y1,Z1
 *   event gone state=S | event back | event restarted pid=P
 *   get KEY = VALUE
 *   set KEY=VALUE: ok | set KEY=VALUE: refused: REASON
 */
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "xtiond_client.h"

static int fail(const char *what, int code) {
    fprintf(stderr, "%s: %s: %s\n", what, xtiond_result_name(code), xtiond_last_error());
    return 1;
}

int main(int argc, char **argv) {
    const char *prefix = NULL, *root = NULL, *config = NULL, *get = NULL, *set = NULL;
    long count = 10, silence_ms = 0;
    for (int i = 1; i + 1 < argc; i += 2) {
        if (!strcmp(argv[i], "--prefix")) prefix = argv[i + 1];
        else if (!strcmp(argv[i], "--root")) root = argv[i + 1];
        else if (!strcmp(argv[i], "--config")) config = argv[i + 1];
        else if (!strcmp(argv[i], "--count")) count = strtol(argv[i + 1], NULL, 10);
        else if (!strcmp(argv[i], "--silence-ms")) silence_ms = strtol(argv[i + 1], NULL, 10);
        else if (!strcmp(argv[i], "--get")) get = argv[i + 1];
        else if (!strcmp(argv[i], "--set")) set = argv[i + 1];
        else { fprintf(stderr, "unknown argument %s\n", argv[i]); return 2; }
    }

    xtiond_client_t *client = NULL;
    int rc = config ? xtiond_open_config(config, 10000, &client)
                    : xtiond_open(prefix, root, 10000, &client);
    if (rc != XTIOND_OK) return fail("open", rc);
    if (silence_ms > 0 && (rc = xtiond_set_silence(client, (uint32_t)silence_ms)) != XTIOND_OK)
        return fail("silence", rc);

    xtiond_status_t status;
    if ((rc = xtiond_status(client, 5000, &status)) != XTIOND_OK) return fail("status", rc);
    printf("status pid=%" PRIu32 " state=%" PRIu32 " device=%s frames_in=%" PRIu64 "\n",
           status.pid, status.device_state, (const char *)status.device, status.frames_in);

    static xtiond_detections_t d; /* 5.3 KB: not on the stack */
    char name[XTIOND_LABEL_NAME_MAX];
    long received = 0;
    while (received < count) {
        rc = xtiond_wait(client, 1000, &d);
        if (rc == XTIOND_TIMEOUT) continue;
        if (rc == XTIOND_GONE) {
            int state = -1;
            xtiond_daemon_state(client, &state);
            printf("event gone state=%d\n", state);
        } else if (rc == XTIOND_BACK) {
            printf("event back\n");
        } else if (rc == XTIOND_RESTARTED) {
            uint32_t pid = 0;
            xtiond_daemon_pid(client, &pid);
            printf("event restarted pid=%" PRIu32 "\n", pid);
        } else if (rc == XTIOND_OK) {
            received++;
            printf("det seq=%" PRIu64 " frame=%" PRIu64 " objects=%" PRIu32
                   " labels_version=%" PRIu32 " layout=%" PRIu32 " out=%" PRIu32
                   " no_plane=%" PRIu32 "\n",
                   d.sequence, d.frame_index, d.num_objects, d.labels_version, d.layout,
                   d.frame, d.no_plane);
            uint32_t n = d.num_objects < XTIOND_MAX_OBJECTS ? d.num_objects : XTIOND_MAX_OBJECTS;
            for (uint32_t i = 0; i < n; i++) {
                const xtiond_object_t *o = &d.objects[i];
                if ((rc = xtiond_label_name(client, o->label_id, name, sizeof name)) != XTIOND_OK)
                    return fail("label name", rc);
                printf("obj seq=%" PRIu64 " track=%" PRIu32 " label=%s label_id=%" PRId32
                       " p=%.9g p_unknown=%.9g pos=%.9g,%.9g,%.9g yaw=%.9g"
                       " box=%.9g,%.9g,%.9g,%.9g,%.9g,%.9g\n",
                       d.sequence, o->track_id, name, o->label_id, o->probability,
                       o->p_unknown, o->position[0], o->position[1], o->position[2], o->yaw,
                       o->box_min[0], o->box_min[1], o->box_min[2], o->box_max[0],
                       o->box_max[1], o->box_max[2]);
            }
        } else {
            return fail("wait", rc);
        }
        fflush(stdout);
    }

    static char reply[XTIOND_REPLY_MAX];
    if (get) {
        if ((rc = xtiond_get(client, get, 5000, reply, sizeof reply)) != XTIOND_OK)
            return fail("get", rc);
        size_t len = strlen(reply);
        while (len > 0 && reply[len - 1] == '\n') reply[--len] = '\0';
        printf("get %s = %s\n", get, reply);
    }
    if (set) {
        /* A change is answered once it is checked (model files loaded, a frame tried): allow
         * 15 s, as xtiond set does. XTIOND_OK or XTIOND_ERR_REFUSED is the outcome whatever
         * the reply buffer; after XTIOND_ERR_TIMEOUT it is not known: read the value back. */
        rc = xtiond_set(client, set, 15000, reply, sizeof reply);
        if (rc == XTIOND_OK) printf("set %s: ok\n", set);
        else if (rc == XTIOND_ERR_REFUSED) printf("set %s: refused: %s\n", set, reply);
        else return fail("set", rc);
    }
    xtiond_close(client);
    return 0;
}
