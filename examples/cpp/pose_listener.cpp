// Prints every fused pose as one JSON line (contract: docs/interfaces.md#6-consumers), through
// the C++ wrapper trolley.hpp.
//
//     pose_listener [--count N] [--timeout S] [--stale S]
//
// Exit 0 after N poses (default 10), 3 when no pose arrives for S seconds (default 5), 2 on bad
// usage, 1 when the bus cannot be joined. Stale/resumed events go to stderr, as in the others.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include <unistd.h>

#include <trolley/trolley.hpp>

using namespace std::chrono;
using seconds_d = duration<double>;

namespace {

std::string num(double x) {
    if (!std::isfinite(x)) return "null";
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.17g", x);  // round-trips: bit-exact values
    return buf;
}

void print_pose(const trolley_Pose& p) {
    const double ve = p.velocity_enu[0], vn = p.velocity_enu[1];
    std::printf(
        "{\"seq\": %llu, \"t\": %s, \"lat\": %s, \"lon\": %s, \"east\": %s, \"north\": %s, "
        "\"yaw\": %s, \"speed\": %s, \"mode\": \"%s\", \"flags\": %u, \"age_s\": %s}\n",
        static_cast<unsigned long long>(p.header.seq),
        num(static_cast<double>(p.header.host_real_ns) / 1e9).c_str(), num(p.lat_deg).c_str(),
        num(p.lon_deg).c_str(), num(p.position_enu[0]).c_str(), num(p.position_enu[1]).c_str(),
        num(p.ypr[0]).c_str(), num(std::sqrt(ve * ve + vn * vn)).c_str(), trolley::mode_name(p),
        static_cast<unsigned>(p.flags), num(trolley::age(p.header).count()).c_str());
    std::fflush(stdout);
}

bool parse(const char* flag, const char* v, double& out) {
    char* end = nullptr;
    out = std::strtod(v, &end);
    if (end == v || *end != '\0' || !(out > 0)) {
        std::fprintf(stderr, "pose_listener: %s %s: not a positive number\n", flag, v);
        return false;
    }
    return true;
}

}  // namespace

int main(int argc, char** argv) {
    double count = 10, timeout_s = 5.0, stale_s = 0.03;
    for (int i = 1; i < argc; i += 2) {
        const std::string a = argv[i];
        double* target = a == "--count" ? &count : a == "--timeout" ? &timeout_s : a == "--stale" ? &stale_s : nullptr;
        if (!target || i + 1 >= argc || !parse(argv[i], argv[i + 1], *target)) {
            if (!target) std::fprintf(stderr, "pose_listener: unknown argument %s\n", argv[i]);
            std::fprintf(stderr, "usage: pose_listener [--count N] [--timeout S] [--stale S]\n");
            return 2;
        }
    }
    try {
        trolley::Client client("pose_listener_cpp_" + std::to_string(getpid()));
        auto poses = client.subscribe<trolley_Pose>();
        const seconds_d timeout(timeout_s), stale(stale_s);
        auto last_pose = steady_clock::now();
        bool is_stale = false;
        for (unsigned long long printed = 0; printed < count;) {
            // Wake at the stale threshold (or the timeout), so that silence is noticed on time.
            const auto slice = std::max<seconds_d>((is_stale ? timeout : stale) - (steady_clock::now() - last_pose),
                                                   microseconds(100));
            const auto pose = poses.wait(slice);
            const seconds_d gap = steady_clock::now() - last_pose;
            if (pose) {
                if (is_stale) {
                    std::fprintf(stderr, "{\"event\": \"resumed\", \"seq\": %llu, \"silent_s\": %.6f}\n",
                                 static_cast<unsigned long long>(pose->header.seq), gap.count());
                    is_stale = false;
                }
                last_pose = steady_clock::now();
                print_pose(*pose);
                ++printed;
                continue;
            }
            if (gap >= timeout) {
                std::fprintf(stderr, "pose_listener: no pose for %g s\n", timeout_s);
                return 3;
            }
            if (!is_stale && gap >= stale) {
                is_stale = true;
                std::fprintf(stderr, "{\"event\": \"stale\", \"silent_s\": %.6f}\n", gap.count());
                client.cleanup_dead_nodes();  // a SIGKILLed publisher's port, for its successor
            }
        }
    } catch (const trolley::Error& e) {
        std::fprintf(stderr, "pose_listener: %s\n", e.what());
        return 1;
    }
    return 0;
}
