/* Prints every fused pose as one JSON line (contract: docs/interfaces.md#6-consumers).
 *
 *     pose_listener [--count N] [--timeout S] [--stale S]
 *
 * Exit 0 after N poses (default 10), 3 when no pose arrives for S seconds (default 5), 2 on bad
 * usage, 1 when the bus cannot be joined. When the poses stop for --stale seconds (default 0.03:
 * three periods of the 100 Hz output) it says so on stderr, and again when they resume. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <trolley/trolley.h>

static int parse_number(const char *flag, const char *v, double *out) {
    char *end = NULL;
    *out = strtod(v, &end);
    if (end == v || *end != '\0' || !(*out > 0)) {
        fprintf(stderr, "pose_listener: %s %s: not a positive number\n", flag, v);
        return -1;
    }
    return 0;
}

static void num(char *buf, size_t n, double x) {
    /* %.17g round-trips every double: the values read are bit-exact. */
    if (isfinite(x)) {
        snprintf(buf, n, "%.17g", x);
    } else {
        snprintf(buf, n, "null");
    }
}

static void print_pose(const trolley_Pose *p) {
    char t[32], lat[32], lon[32], e[32], no[32], yaw[32], sp[32], age[32];
    const double ve = p->velocity_enu[0], vn = p->velocity_enu[1];
    num(t, sizeof t, (double)p->header.host_real_ns / 1e9);
    num(lat, sizeof lat, p->lat_deg);
    num(lon, sizeof lon, p->lon_deg);
    num(e, sizeof e, p->position_enu[0]);
    num(no, sizeof no, p->position_enu[1]);
    num(yaw, sizeof yaw, p->ypr[0]);
    num(sp, sizeof sp, sqrt(ve * ve + vn * vn));
    num(age, sizeof age, trolley_age_s(&p->header));
    printf("{\"seq\": %llu, \"t\": %s, \"lat\": %s, \"lon\": %s, \"east\": %s, \"north\": %s, "
           "\"yaw\": %s, \"speed\": %s, \"mode\": \"%s\", \"flags\": %u, \"age_s\": %s}\n",
           (unsigned long long)p->header.seq, t, lat, lon, e, no, yaw, sp,
           trolley_pose_mode_name(p->mode), (unsigned)p->flags, age);
    fflush(stdout);
}

int main(int argc, char **argv) {
    double count = 10, timeout = 5.0, stale = 0.03;
    for (int i = 1; i < argc; i++) {
        double *target = !strcmp(argv[i], "--count")     ? &count
                         : !strcmp(argv[i], "--timeout") ? &timeout
                         : !strcmp(argv[i], "--stale")   ? &stale
                                                         : NULL;
        if (!target || i + 1 >= argc || parse_number(argv[i], argv[i + 1], target)) {
            if (!target) fprintf(stderr, "pose_listener: unknown argument %s\n", argv[i]);
            fprintf(stderr, "usage: pose_listener [--count N] [--timeout S] [--stale S]\n");
            return 2;
        }
        i++;
    }

    char node[64];
    snprintf(node, sizeof node, "pose_listener_c_%d", (int)getpid());
    trolley_client *client = NULL;
    trolley_subscriber *poses = NULL;
    int32_t s = trolley_client_open(node, &client);
    if (s == TROLLEY_OK) s = trolley_subscribe(client, "trolley/estimator/pose", &poses);
    if (s != TROLLEY_OK) {
        fprintf(stderr, "pose_listener: %s: %s\n", trolley_status_name(s), trolley_last_error());
        trolley_client_close(client);
        return 1;
    }

    int rc = 0, is_stale = 0;
    unsigned long long printed = 0;
    uint64_t last_pose_ns = trolley_now_monotonic_ns();
    while (printed < (unsigned long long)count) {
        /* Wake at the stale threshold (or the timeout), so that silence is noticed on time. */
        const double silent = (double)(trolley_now_monotonic_ns() - last_pose_ns) * 1e-9;
        double slice = (is_stale ? timeout : stale) - silent;
        if (slice < 1e-4) slice = 1e-4;
        trolley_Pose pose;
        const int32_t s = trolley_subscriber_wait(poses, &pose, sizeof pose, (int64_t)(slice * 1e9));
        const double gap = (double)(trolley_now_monotonic_ns() - last_pose_ns) * 1e-9;
        if (s == TROLLEY_OK) {
            if (is_stale) {
                fprintf(stderr, "{\"event\": \"resumed\", \"seq\": %llu, \"silent_s\": %.6f}\n",
                        (unsigned long long)pose.header.seq, gap);
                is_stale = 0;
            }
            last_pose_ns = trolley_now_monotonic_ns();
            print_pose(&pose);
            printed++;
        } else if (s == TROLLEY_TIMEOUT) {
            if (gap >= timeout) {
                fprintf(stderr, "pose_listener: no pose for %g s\n", timeout);
                rc = 3;
                break;
            }
            if (!is_stale && gap >= stale) {
                is_stale = 1;
                fprintf(stderr, "{\"event\": \"stale\", \"silent_s\": %.6f}\n", gap);
                /* A SIGKILLed publisher leaves its port behind: clear it so that its restarted
                 * successor is seen at once. */
                trolley_client_cleanup_dead_nodes(client);
            }
        } else {
            fprintf(stderr, "pose_listener: %s: %s\n", trolley_status_name(s), trolley_last_error());
            rc = 1;
            break;
        }
    }
    trolley_subscriber_close(poses);
    trolley_client_close(client);
    return rc;
}
