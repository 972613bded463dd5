/* trolley — attach a controller to the fused pose (and every other topic) of trolley's
 * shared-memory bus, from C.
 *
 *     #include <trolley/trolley.h>
 *     cc app.c $(pkg-config --cflags --libs trolley)
 *
 * Every message struct (trolley_Pose, trolley_VehicleState, ...) is in trolley/messages.h,
 * generated from the Rust definitions with static asserts on every size and offset. Units SI,
 * world frame ENU (x east, y north, z up), body frame FLU, yaw 0 = east counter-clockwise.
 *
 * Status codes: functions that can fail return TROLLEY_OK (0), a positive "no data" code, or a
 * negative error; trolley_last_error() then says what happened (per thread).
 *
 * Threads: a client and its subscribers belong to the thread that opened the client (iceoryx2's
 * single-threaded ipc service). Open one client per thread that reads; handles of different
 * clients may be used on different threads at the same time. trolley_last_error,
 * trolley_status_name, trolley_pose_* and trolley_layout_* may be called from any thread.
 *
 * Permissions: the bus's files belong to the user that runs the services (`trolley` on the
 * vehicle) and are owner-only; a consumer running as another user gets TROLLEY_E_PERMISSION
 * from trolley_client_open at once. */
#ifndef TROLLEY_H
#define TROLLEY_H

#include <stddef.h>
#include <stdint.h>

#include "messages.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ---- status codes ---------------------------------------------------------------------- */

/** Success. */
#define TROLLEY_OK 0
/** trolley_subscriber_wait: no sample arrived within the timeout. */
#define TROLLEY_TIMEOUT 1
/** trolley_subscriber_latest / _try_next: no sample (yet). */
#define TROLLEY_NO_DATA 2
/** A NULL pointer, a bad string, an unknown topic, or a buffer of the wrong size. */
#define TROLLEY_E_ARGUMENT (-1)
/** The bus belongs to another user (owner-only files): run as that user. */
#define TROLLEY_E_PERMISSION (-2)
/** iceoryx2 failed; trolley_last_error() says what was being done and why. */
#define TROLLEY_E_BUS (-3)
/** A bug in the library (a caught panic); trolley_last_error() says where. */
#define TROLLEY_E_INTERNAL (-4)

/** trolley_subscriber_wait without a time limit. */
#define TROLLEY_WAIT_FOREVER ((int64_t)-1)

/** The last error of the calling thread, or "": valid until the next failing call on this
 *  thread. Never NULL. */
const char *trolley_last_error(void);
/** The name of a status code ("TROLLEY_TIMEOUT"), or "unknown status". Never NULL. */
const char *trolley_status_name(int32_t status);
/** The library's version ("0.1.0"). Never NULL. */
const char *trolley_version(void);

/* ---- the client: one node in the bus domain --------------------------------------------- */

/** A joined bus domain (opaque). */
typedef struct TrolleyClient trolley_client;
/** A reader of one topic (opaque). */
typedef struct TrolleySubscriber trolley_subscriber;

/** Joins the bus domain of TROLLEY_BUS_PREFIX / TROLLEY_BUS_ROOT (defaults "trolley_",
 *  "/tmp/iceoryx2/", as every trolley process) as node `node_name` (NULL: "c_client").
 *  On TROLLEY_OK, *out is the client; close it with trolley_client_close. */
int32_t trolley_client_open(const char *node_name, trolley_client **out);
/** Leaves the bus. NULL is ignored. Subscribers opened from it stay valid until closed. */
void trolley_client_close(trolley_client *client);
/** Removes what crashed processes left in the domain; calling it about once a second while a
 *  publisher is silent lets a restarted one be seen at once. NULL is ignored. */
void trolley_client_cleanup_dead_nodes(trolley_client *client);

/* ---- subscribers ------------------------------------------------------------------------ */

/** Subscribes to `topic` ("trolley/estimator/pose", "trolley/pacmod/vehicle", ...; the
 *  "trolley/" prefix may be left out). A new subscriber first receives the publisher's last
 *  sample, which may be old: check trolley_age_s. */
int32_t trolley_subscribe(trolley_client *client, const char *topic, trolley_subscriber **out);
/** Unsubscribes. NULL is ignored. */
void trolley_subscriber_close(trolley_subscriber *sub);

/** The next sample (oldest first), copied to `out`; `size` must be the payload's
 *  (sizeof(trolley_Pose) for the pose). Returns at once when one is waiting, else blocks
 *  without polling for at most `timeout_ns` (TROLLEY_WAIT_FOREVER: no limit).
 *  TROLLEY_OK or TROLLEY_TIMEOUT (or an error). */
int32_t trolley_subscriber_wait(trolley_subscriber *sub, void *out, size_t size, int64_t timeout_ns);
/** The next sample if one is waiting (TROLLEY_OK), else TROLLEY_NO_DATA. Never blocks. */
int32_t trolley_subscriber_try_next(trolley_subscriber *sub, void *out, size_t size);
/** The newest sample received so far — what a controller acts on — skipping older unread ones;
 *  TROLLEY_NO_DATA before the first. Never blocks. */
int32_t trolley_subscriber_latest(trolley_subscriber *sub, void *out, size_t size);
/** Samples received since the subscriber opened (0 for NULL). */
uint64_t trolley_subscriber_received(const trolley_subscriber *sub);
/** Samples lost while the subscriber was behind: the bus drops the oldest, never waits. */
uint64_t trolley_subscriber_lost(const trolley_subscriber *sub);
/** The payload's versioned type name ("trolley::Pose/v1"), "" for NULL. Never NULL. */
const char *trolley_subscriber_type_name(const trolley_subscriber *sub);
/** The payload's size in bytes (0 for NULL). */
size_t trolley_subscriber_payload_size(const trolley_subscriber *sub);

/* ---- judging a pose --------------------------------------------------------------------- */

/** CLOCK_MONOTONIC now, ns: the clock of every header.host_mono_ns. */
uint64_t trolley_now_monotonic_ns(void);
/** Seconds since header->host_mono_ns (0 for a future stamp, NaN for NULL). */
double trolley_age_s(const trolley_Header *header);

/** The pose may be acted on. */
#define TROLLEY_POSE_USABLE 0
/** Older than the allowed age: the estimator is late, stopped or gone. */
#define TROLLEY_POSE_STALE 1
/** The filter is still initialising (no datum or no heading yet). */
#define TROLLEY_POSE_INITIALIZING 2
/** The IMU or the vehicle input timed out: the pose is only a prediction. */
#define TROLLEY_POSE_INPUT_TIMED_OUT 3

/** Whether `pose` may be acted on: at most `max_age_s` old, initialised, IMU and vehicle inputs
 *  alive (dead reckoning is accepted). TROLLEY_POSE_USABLE or the first reason it is not
 *  (TROLLEY_POSE_STALE for NULL). */
int32_t trolley_pose_verdict(const trolley_Pose *pose, double max_age_s);
/** The name of a trolley_Pose.mode value as in poses.csv: "initializing", "ins", "raw",
 *  "dead_reckoning". Never NULL. */
const char *trolley_pose_mode_name(uint8_t mode);

/* ---- layouts, for bindings that mirror the structs -------------------------------------- */

/** The size of message struct `name` ("Pose" or "trolley::Pose/v1") in the library, 0 if
 *  unknown. */
size_t trolley_layout_size(const char *name);
/** The offset of `field` in message struct `name` in the library, -1 if unknown. */
int64_t trolley_layout_offset(const char *name, const char *field);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* TROLLEY_H */
