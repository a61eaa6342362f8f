/*
 * xtiond_client.h: the xtiond client for C and C++ robot controllers (libxtiond_client.so).
 *
 * Link with -lxtiond_client; nothing else is needed: no iceoryx2 C bindings, no Rust. The
 * library is the Rust client (crate xtiond-client) behind a C ABI: it waits for detections,
 * resolves label names from the daemon's label table, reads status, gets and sets
 * parameters, and follows the daemon across restarts by itself (see xtiond_wait).
 *
 * The messages are the structs of xtiond_ipc.h, installed beside this header (both in
 * client/c/include in a source checkout; byte for byte the daemon's own; see docs/ipc.md
 * for every field). That header also serves programs that use iceoryx2's own bindings
 * instead of this library.
 *
 * Conventions:
 *   - every function returns an int result code: XTIOND_OK (0), a positive outcome
 *     (XTIOND_TIMEOUT, and xtiond_wait's events), or a negative XTIOND_ERR_*; after an error
 *     xtiond_last_error() says what went wrong (a message of the calling thread, valid until
 *     its next call into the library; "" after a success, except after an xtiond_set applied
 *     whose reply was cut to fit its buffer, where it says so);
 *   - NULL pointers, strings that are not UTF-8 and out-of-range arguments are errors, never
 *     crashes; no panic of the Rust side crosses into C (XTIOND_ERR_PANIC, a bug to report);
 *   - an xtiond_client_t * is a token, not an address: the library looks every handle up
 *     before it uses it, so one it did not hand out (made up, uninitialised) or one closed
 *     already (used after xtiond_close, closed twice) is XTIOND_ERR_HANDLE, never a crash or
 *     a read of freed memory; tokens are not reused;
 *   - timeout_ms is the longest a call waits. 0 waits for nothing: xtiond_open tries once,
 *     xtiond_wait and xtiond_status return only what has already arrived, and xtiond_get and
 *     xtiond_set, whose answer needs a round trip to the daemon, refuse 0
 *     (XTIOND_ERR_ARGUMENT) and send nothing;
 *   - a client belongs to the thread that opened it (iceoryx2's ports are per thread): from
 *     another thread its functions fail with XTIOND_ERR_WRONG_THREAD; open one per thread;
 *   - the daemon's shared memory is owner-only: run the controller as the daemon's user
 *     (XTIOND_ERR_PERMISSION otherwise).
 *
 * tests/e2e/c_client.rs checks this header against the library: every prototype against the
 * Rust definition, every exported symbol, every code; and builds and runs examples/c and
 * examples/cpp against a running daemon.
 */
#ifndef XTIOND_CLIENT_H
#define XTIOND_CLIENT_H

#include <stddef.h>
#include <stdint.h>

#include "xtiond_ipc.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ---- result codes ------------------------------------------------------------------------ */

#define XTIOND_OK 0
#define XTIOND_TIMEOUT 1    /* xtiond_wait: nothing within the timeout (not an error) */
#define XTIOND_GONE 2       /* xtiond_wait event: the daemon went away (xtiond_daemon_state says how) */
#define XTIOND_BACK 3       /* xtiond_wait event: messages again after XTIOND_GONE */
#define XTIOND_RESTARTED 4  /* xtiond_wait event: another daemon process (xtiond_daemon_pid) */

#define XTIOND_ERR_NULL (-1)             /* a required pointer was NULL */
#define XTIOND_ERR_UTF8 (-2)             /* a string was not UTF-8 */
#define XTIOND_ERR_ARGUMENT (-3)         /* an argument out of range (empty, too long, 0) */
#define XTIOND_ERR_BUFFER_TOO_SMALL (-4) /* the text was truncated to fit; the message says how much is needed */
#define XTIOND_ERR_NOT_RUNNING (-5)      /* no daemon with this prefix and root */
#define XTIOND_ERR_PERMISSION (-6)       /* the daemon runs as another user */
#define XTIOND_ERR_TIMEOUT (-7)          /* the daemon did not answer in time */
#define XTIOND_ERR_REFUSED (-8)          /* get/set refused by the daemon (the reason in the reply) */
#define XTIOND_ERR_CONFIG (-9)           /* xtiond_open_config: the file cannot be read or parsed */
#define XTIOND_ERR_IPC (-10)             /* another iceoryx2 failure (the message names the service) */
#define XTIOND_ERR_WRONG_THREAD (-11)    /* the client was opened on another thread */
#define XTIOND_ERR_PANIC (-12)           /* an internal error of the library (a bug) */
#define XTIOND_ERR_HANDLE (-13)          /* not a client this library opened, or closed already */

/* xtiond_daemon_state */
#define XTIOND_DAEMON_UP 0      /* messages arrive */
#define XTIOND_DAEMON_SILENT 1  /* gone: no detections and no status for the silence */
#define XTIOND_DAEMON_DIED 2    /* gone: its process died (SIGKILL, crash) */
#define XTIOND_DAEMON_STOPPED 3 /* gone: it withdrew its services (stopped normally) */

/* Buffer sizes that always suffice. */
#define XTIOND_LABEL_NAME_MAX 64                        /* xtiond_label_name */
#define XTIOND_REPLY_MAX XTIOND_CONTROL_REPLY_LEN       /* xtiond_get, xtiond_set (8192) */

/* ---- the client -------------------------------------------------------------------------- */

typedef struct xtiond_client xtiond_client_t; /* opaque */

/* The library's version, e.g. "0.1.0" (static string). */
const char *xtiond_version(void);

/* The calling thread's last error message ("" after a success). */
const char *xtiond_last_error(void);

/* The name of a result code, e.g. "XTIOND_ERR_TIMEOUT" (static string). */
const char *xtiond_result_name(int code);

/* Open a client of the daemon with ipc.prefix `prefix` (NULL: "xtiond") and ipc.root
 * `ipc_root` (NULL: iceoryx2's default, /tmp/iceoryx2; "" is XTIOND_ERR_ARGUMENT), retrying up
 * to `timeout_ms` while no daemon runs (XTIOND_ERR_NOT_RUNNING after that; 0: one try). A
 * client creates nothing: where ipc_root does not exist no daemon runs, and it stays absent.
 * On success *out is the client, to be closed with xtiond_close; on failure it is NULL. */
int xtiond_open(const char *prefix, const char *ipc_root, uint32_t timeout_ms,
                xtiond_client_t **out);

/* As xtiond_open, with the prefix and root of the [ipc] section of a daemon configuration file
 * (e.g. "/etc/xtiond/xtiond.toml"; defaults where the section or a key is absent). The file
 * is read as the daemon reads it: a regular file of at most 1 MB, opened without waiting (a
 * FIFO, a device such as /dev/zero or a directory is XTIOND_ERR_CONFIG at once). */
int xtiond_open_config(const char *config_file, uint32_t timeout_ms, xtiond_client_t **out);

/* Close a client (NULL: nothing). On another thread than its own the client is left open. A
 * handle that is not a live client of this library (closed already, made up) is left alone:
 * xtiond_last_error() says so. After it, `client` is XTIOND_ERR_HANDLE to every function. */
void xtiond_close(xtiond_client_t *client);

/* No detections and no status for `silence_ms` (default 1000; not 0): the daemon is reported
 * gone (XTIOND_GONE, state XTIOND_DAEMON_SILENT). A daemon whose process died or that
 * stopped is reported sooner, within about 100-200 ms. */
int xtiond_set_silence(xtiond_client_t *client, uint32_t silence_ms);

/* Wait up to `timeout_ms` for the next message, and return:
 *   XTIOND_OK         detections, copied into *out; their label ids resolve with
 *                     xtiond_label_name (the label table they refer to has arrived);
 *   XTIOND_GONE       the daemon went away: stop relying on the last detections; reported
 *                     once; keep calling xtiond_wait, the client resumes by itself;
 *   XTIOND_BACK       messages again after XTIOND_GONE;
 *   XTIOND_RESTARTED  another daemon process (new pid): its track ids and its label table are
 *                     its own, its sequence numbers start at 0; label names already follow it;
 *   XTIOND_TIMEOUT    none of these within the timeout;
 * or an error. *out is written only with XTIOND_OK, in the layout of xtiond_ipc.h
 * (XTIOND_DETECTIONS_LAYOUT; out->frame says which frame its numbers are in). A daemon of
 * another detections layout is refused when the client opens (XTIOND_ERR_IPC, the message
 * says "another message layout" and names this library's), never read. */
int xtiond_wait(xtiond_client_t *client, uint32_t timeout_ms, xtiond_detections_t *out);

/* The daemon as the client last saw it: XTIOND_DAEMON_UP or a gone state, into *state. */
int xtiond_daemon_state(xtiond_client_t *client, int *state);

/* The daemon's pid from its last status (0 before the first), into *pid. */
int xtiond_daemon_pid(xtiond_client_t *client, uint32_t *pid);

/* The number of names in the label table held (ids 0 .. count-1), into *count. */
int xtiond_label_count(xtiond_client_t *client, uint32_t *count);

/* The name of `label_id`, NUL-terminated into buf (buf_len bytes; XTIOND_LABEL_NAME_MAX always
 * suffice): the table's name, "unclassified" (XTIOND_LABEL_UNCLASSIFIED), "unknown"
 * (XTIOND_LABEL_UNKNOWN), or "label#N" for an id the table does not have. */
int xtiond_label_name(xtiond_client_t *client, int32_t label_id, char *buf, size_t buf_len);

/* The daemon's current status into *out: the last one received if recent (it sends 5 a
 * second), else the next, waiting up to `timeout_ms` (XTIOND_ERR_TIMEOUT when none comes; 0:
 * the last one if recent, else XTIOND_ERR_TIMEOUT at once). */
int xtiond_status(xtiond_client_t *client, uint32_t timeout_ms, xtiond_status_t *out);

/* Read parameter `key` (e.g. "classify.threshold"; NULL: the whole configuration) as TOML
 * text into buf ("0.5"; XTIOND_REPLY_MAX bytes always suffice), waiting up to `timeout_ms`
 * (a GET is answered at once: 1000 is plenty; 0 is XTIOND_ERR_ARGUMENT). An unknown key:
 * XTIOND_ERR_REFUSED, the reason in buf (cut to fit) and in xtiond_last_error() (whole). A
 * value that does not fit buf: XTIOND_ERR_BUFFER_TOO_SMALL (buf holds what fits). */
int xtiond_get(xtiond_client_t *client, const char *key, uint32_t timeout_ms, char *buf,
               size_t buf_len);

/* Set parameters: `assignments` holds one key=value per line ("classify.threshold=0.6"),
 * applied together from the next frame, or none of them. The daemon answers once the change
 * is checked (its model files loaded, the pipeline tried on a frame): allow 15000 ms (0 is
 * XTIOND_ERR_ARGUMENT, nothing sent). The code is the outcome whatever reply_len:
 *   XTIOND_OK           applied; reply holds the values now in force, "key = value" lines;
 *   XTIOND_ERR_REFUSED  nothing changed; the reason in reply and in xtiond_last_error();
 *   XTIOND_ERR_TIMEOUT  no answer in time: the outcome is not known (read it back with
 *                       xtiond_get);
 * or another error (nothing was sent). A reply longer than reply_len is cut to fit
 * (NUL-terminated; XTIOND_REPLY_MAX bytes always suffice) and xtiond_last_error() then says
 * how many bytes it needed, after XTIOND_OK too. */
int xtiond_set(xtiond_client_t *client, const char *assignments, uint32_t timeout_ms,
               char *reply, size_t reply_len);

#ifdef __cplusplus
}
#endif

#endif /* XTIOND_CLIENT_H */
