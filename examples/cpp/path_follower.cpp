// A pure-pursuit path follower on trolley's fused pose: what a controller on the cart would
// compute, without driving anything (it sends no CAN; it logs the commands it would send).
//
//     path_follower --waypoints FILE [--rate HZ] [--lookahead M] [--wheelbase M]
//                   [--steering-ratio R] [--max-wheel-deg D] [--speed MPS] [--max-age S]
//                   [--seconds S] [--log-every N]
//
// FILE: CSV with a header naming `east` and `north` (m, ENU about the estimator's datum) and
// optionally `speed` (m/s) — `truth.csv` of `trolley demo` is one. Every cycle (default 100 Hz)
// it reads the newest pose; when the pose is usable (fresh, initialised, inputs alive) it
// computes the road-wheel angle by pure pursuit from the rear axle (the pose's reference
// point), the steering-wheel angle through the steering ratio, and the speed (the waypoint's,
// slowed in curves and to a stop at the end); when it is not, it commands a stop and says why.
// One JSON line per logged cycle on stdout.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <trolley/trolley.hpp>

namespace {

struct Waypoint {
    double east, north, speed;
};

struct Settings {
    std::string waypoints;
    double rate_hz = 100, lookahead_m = 4.0, wheelbase_m = 2.4, steering_ratio = 21.0;
    double max_wheel_rad = 35.0 * M_PI / 180.0, speed_mps = 2.5, max_age_s = 0.05;
    double seconds = 0;  // 0: until the path ends
    long log_every = 10;
};

struct Command {
    bool engaged;
    const char* reason;
    double road_wheel_rad, steering_wheel_rad, speed_mps;
    size_t target;
    double cross_track_m;
};

[[noreturn]] void usage(const std::string& why) {
    std::fprintf(stderr, "path_follower: %s\nusage: path_follower --waypoints FILE [--rate HZ] "
                 "[--lookahead M] [--wheelbase M] [--steering-ratio R] [--max-wheel-deg D] "
                 "[--speed MPS] [--max-age S] [--seconds S] [--log-every N]\n", why.c_str());
    std::exit(2);
}

Settings parse(int argc, char** argv) {
    Settings s;
    for (int i = 1; i < argc; i += 2) {
        const std::string flag = argv[i];
        if (i + 1 >= argc) usage(flag + " needs a value");
        const std::string v = argv[i + 1];
        if (flag == "--waypoints") { s.waypoints = v; continue; }
        char* end = nullptr;
        const double x = std::strtod(v.c_str(), &end);
        if (end == v.c_str() || *end || !(x >= 0)) usage(flag + " " + v + ": not a number >= 0");
        if (flag == "--rate") s.rate_hz = x;
        else if (flag == "--lookahead") s.lookahead_m = x;
        else if (flag == "--wheelbase") s.wheelbase_m = x;
        else if (flag == "--steering-ratio") s.steering_ratio = x;
        else if (flag == "--max-wheel-deg") s.max_wheel_rad = x * M_PI / 180.0;
        else if (flag == "--speed") s.speed_mps = x;
        else if (flag == "--max-age") s.max_age_s = x;
        else if (flag == "--seconds") s.seconds = x;
        else if (flag == "--log-every") s.log_every = std::max(1L, static_cast<long>(x));
        else usage("unknown argument " + flag);
    }
    if (s.waypoints.empty()) usage("--waypoints is required");
    if (!(s.rate_hz > 0 && s.lookahead_m > 0 && s.wheelbase_m > 0 && s.steering_ratio > 0))
        usage("--rate, --lookahead, --wheelbase and --steering-ratio must be > 0");
    return s;
}

std::vector<Waypoint> load(const Settings& s) {
    std::ifstream f(s.waypoints);
    if (!f) usage("--waypoints " + s.waypoints + ": cannot read");
    std::string line;
    std::getline(f, line);
    std::vector<std::string> names;
    std::stringstream hs(line);
    for (std::string c; std::getline(hs, c, ',');) names.push_back(c);
    auto col = [&](const char* n) {
        auto it = std::find(names.begin(), names.end(), n);
        return it == names.end() ? -1 : static_cast<int>(it - names.begin());
    };
    const int ce = col("east"), cn = col("north"), cs = col("speed");
    if (ce < 0 || cn < 0) usage("--waypoints " + s.waypoints + ": the header must name east and north");
    std::vector<Waypoint> path;
    while (std::getline(f, line)) {
        std::vector<double> v;
        std::stringstream ls(line);
        for (std::string c; std::getline(ls, c, ',');) v.push_back(std::strtod(c.c_str(), nullptr));
        if (static_cast<int>(v.size()) <= std::max(ce, cn)) continue;
        const Waypoint w{v[ce], v[cn], cs >= 0 && cs < static_cast<int>(v.size()) ? v[cs] : s.speed_mps};
        // Thin to about one point per 0.5 m (a 10 Hz truth file repeats points at rest).
        if (path.empty() || std::hypot(w.east - path.back().east, w.north - path.back().north) >= 0.5)
            path.push_back(w);
    }
    if (path.size() < 2) usage("--waypoints " + s.waypoints + ": fewer than two distinct points");
    return path;
}

// The pure-pursuit command from the rear axle at (e, n) heading yaw.
Command pursue(const Settings& s, const std::vector<Waypoint>& path, size_t& progress,
               double e, double n, double yaw) {
    // Progress along the path: the closest point ahead of the last one (never backwards).
    size_t best = progress;
    double best_d = INFINITY;
    for (size_t i = progress; i < std::min(path.size(), progress + 200); ++i) {
        const double d = std::hypot(path[i].east - e, path[i].north - n);
        if (d < best_d) { best_d = d; best = i; }
    }
    progress = best;
    size_t target = best;
    while (target + 1 < path.size() &&
           std::hypot(path[target].east - e, path[target].north - n) < s.lookahead_m)
        ++target;
    const double dx = path[target].east - e, dy = path[target].north - n;
    const double ld = std::max(std::hypot(dx, dy), 1e-3);
    const double alpha = std::atan2(dy, dx) - yaw;  // target bearing in the body frame (FLU)
    double wheel = std::atan2(2.0 * s.wheelbase_m * std::sin(alpha), ld);
    wheel = std::clamp(wheel, -s.max_wheel_rad, s.max_wheel_rad);
    const double curvature = 2.0 * std::sin(alpha) / ld;
    const double end_m = std::hypot(path.back().east - e, path.back().north - n);
    double speed = path[best].speed > 0 ? std::min(path[best].speed, s.speed_mps) : s.speed_mps;
    speed = std::min(speed, std::sqrt(1.5 / std::max(std::fabs(curvature), 1e-6)));  // ≤ 1.5 m/s² lateral
    if (target + 1 == path.size()) speed = std::min(speed, 0.5 * end_m);  // stop at the end
    if (end_m < 0.5 && target + 1 == path.size()) speed = 0;
    return Command{true, "following", wheel, wheel * s.steering_ratio, speed, target, best_d};
}

}  // namespace

int main(int argc, char** argv) {
    const Settings s = parse(argc, argv);
    const std::vector<Waypoint> path = load(s);
    try {
        trolley::Client client("path_follower");
        auto poses = client.subscribe<trolley_Pose>();
        const auto period = std::chrono::duration<double>(1.0 / s.rate_hz);
        const auto start = std::chrono::steady_clock::now();
        auto next = start;
        size_t progress = 0;
        for (long cycle = 0;; ++cycle) {
            next += std::chrono::duration_cast<std::chrono::steady_clock::duration>(period);
            std::this_thread::sleep_until(next);
            const auto pose = poses.latest();
            Command c{false, "no pose yet", 0, 0, 0, progress, NAN};
            if (pose) {
                switch (trolley::verdict(*pose, std::chrono::duration<double>(s.max_age_s))) {
                case trolley::Verdict::Usable:
                    c = pursue(s, path, progress, pose->position_enu[0], pose->position_enu[1], pose->ypr[0]);
                    break;
                case trolley::Verdict::Stale: c.reason = "pose stale"; break;
                case trolley::Verdict::Initializing: c.reason = "estimator initialising"; break;
                case trolley::Verdict::InputTimedOut: c.reason = "an input timed out"; break;
                }
            }
            if (cycle % s.log_every == 0 || !c.engaged) {
                std::printf("{\"cycle\": %ld, \"engaged\": %s, \"reason\": \"%s\", \"seq\": %lld, "
                            "\"age_s\": %.4f, \"road_wheel_rad\": %.4f, \"steering_wheel_rad\": %.3f, "
                            "\"speed_mps\": %.2f, \"target\": %zu, \"cross_track_m\": %.3f}\n",
                            cycle, c.engaged ? "true" : "false", c.reason,
                            pose ? static_cast<long long>(pose->header.seq) : -1LL,
                            pose ? trolley::age(pose->header).count() : -1.0, c.road_wheel_rad,
                            c.steering_wheel_rad, c.speed_mps, c.target,
                            std::isfinite(c.cross_track_m) ? c.cross_track_m : -1.0);
                std::fflush(stdout);
            }
            const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
            if ((s.seconds > 0 && elapsed >= s.seconds) || (c.engaged && c.speed_mps == 0 && progress + 2 >= path.size()))
                break;
            if (cycle % static_cast<long>(s.rate_hz) == 0) client.cleanup_dead_nodes();
        }
    } catch (const trolley::Error& e) {
        std::fprintf(stderr, "path_follower: %s\n", e.what());
        return 1;
    }
    return 0;
}
