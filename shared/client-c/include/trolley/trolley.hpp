// trolley — C++17 header-only wrapper over the C library (trolley.h): RAII handles,
// std::chrono timeouts, std::optional results, errors as trolley::Error exceptions.
//
//     trolley::Client client("my_controller");
//     auto poses = client.subscribe<trolley_Pose>();            // trolley/estimator/pose
//     while (auto pose = poses.wait(std::chrono::milliseconds(50))) {
//         if (trolley::verdict(*pose, std::chrono::milliseconds(50)) == trolley::Verdict::Usable)
//             steer(pose->position_enu[0], pose->position_enu[1], pose->ypr[0]);
//     }
//
// Threads: as in trolley.h — a Client and its Subscribers stay on the thread that made the
// Client; one Client per reading thread.
#ifndef TROLLEY_HPP
#define TROLLEY_HPP

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>

#include "trolley.h"

namespace trolley {

/// A failed call: the status code and the library's message.
class Error : public std::runtime_error {
public:
    Error(int32_t status, const std::string& what) : std::runtime_error(what), status_(status) {}
    /// The status code (TROLLEY_E_PERMISSION, TROLLEY_E_BUS, ...).
    int32_t status() const noexcept { return status_; }
    /// True when the bus belongs to another user: run as the user that runs the services.
    bool permission_denied() const noexcept { return status_ == TROLLEY_E_PERMISSION; }

private:
    int32_t status_;
};

namespace detail {
inline void check(int32_t status, const char* doing) {
    if (status < 0) {
        throw Error(status, std::string(doing) + ": " + trolley_last_error());
    }
}
struct ClientClose {
    void operator()(trolley_client* c) const noexcept { trolley_client_close(c); }
};
struct SubscriberClose {
    void operator()(trolley_subscriber* s) const noexcept { trolley_subscriber_close(s); }
};
}  // namespace detail

/// The topic a message type is published on by default (the topic with that payload).
template <class T> struct DefaultTopic;
template <> struct DefaultTopic<trolley_Pose> { static constexpr const char* name = "trolley/estimator/pose"; };
template <> struct DefaultTopic<trolley_ImuSample> { static constexpr const char* name = "trolley/vn300/imu"; };
template <> struct DefaultTopic<trolley_GnssFix> { static constexpr const char* name = "trolley/vn300/gnss"; };
template <> struct DefaultTopic<trolley_InsSolution> { static constexpr const char* name = "trolley/vn300/ins"; };
template <> struct DefaultTopic<trolley_VehicleState> { static constexpr const char* name = "trolley/pacmod/vehicle"; };

/// A reader of one topic with payload `T` (a struct of messages.h).
template <class T>
class Subscriber {
public:
    /// The next sample, oldest first; blocks (no polling) for at most `timeout`.
    /// std::nullopt when nothing arrived in time.
    template <class Rep, class Period>
    std::optional<T> wait(std::chrono::duration<Rep, Period> timeout) {
        T out;
        const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(timeout).count();
        const int32_t s = trolley_subscriber_wait(sub_.get(), &out, sizeof out, ns < 0 ? 0 : ns);
        detail::check(s, "wait");
        return s == TROLLEY_OK ? std::optional<T>(out) : std::nullopt;
    }
    /// The next sample if one is waiting; never blocks.
    std::optional<T> try_next() { return read(trolley_subscriber_try_next, "try_next"); }
    /// The newest sample received so far (older unread ones are skipped); never blocks.
    std::optional<T> latest() { return read(trolley_subscriber_latest, "latest"); }
    /// Samples received since the subscriber opened.
    uint64_t received() const noexcept { return trolley_subscriber_received(sub_.get()); }
    /// Samples the bus dropped while this subscriber was behind.
    uint64_t lost() const noexcept { return trolley_subscriber_lost(sub_.get()); }

private:
    friend class Client;
    explicit Subscriber(trolley_subscriber* s) : sub_(s) {
        if (trolley_subscriber_payload_size(s) != sizeof(T)) {
            throw Error(TROLLEY_E_ARGUMENT, std::string("topic carries ") +
                                                trolley_subscriber_type_name(s) +
                                                ", not the requested struct");
        }
    }
    std::optional<T> read(int32_t (*f)(trolley_subscriber*, void*, size_t), const char* doing) {
        T out;
        const int32_t s = f(sub_.get(), &out, sizeof out);
        detail::check(s, doing);
        return s == TROLLEY_OK ? std::optional<T>(out) : std::nullopt;
    }
    std::unique_ptr<trolley_subscriber, detail::SubscriberClose> sub_;
};

/// A joined bus domain (TROLLEY_BUS_PREFIX / TROLLEY_BUS_ROOT, like every trolley process).
class Client {
public:
    /// Joins as node `node_name`; throws Error (permission_denied() when another user owns the
    /// bus).
    explicit Client(const std::string& node_name = "cpp_client") {
        trolley_client* c = nullptr;
        detail::check(trolley_client_open(node_name.c_str(), &c), "join the bus");
        client_.reset(c);
    }
    /// A subscriber of `topic` (default: the topic that carries `T`).
    template <class T>
    Subscriber<T> subscribe(const std::string& topic = DefaultTopic<T>::name) {
        trolley_subscriber* s = nullptr;
        detail::check(trolley_subscribe(client_.get(), topic.c_str(), &s), "subscribe");
        return Subscriber<T>(s);
    }
    /// Removes what crashed processes left behind (call about once a second while silent).
    void cleanup_dead_nodes() noexcept { trolley_client_cleanup_dead_nodes(client_.get()); }

private:
    std::unique_ptr<trolley_client, detail::ClientClose> client_;
};

/// Time since the header's host_mono_ns.
inline std::chrono::duration<double> age(const trolley_Header& h) {
    return std::chrono::duration<double>(trolley_age_s(&h));
}

/// Whether a pose may be acted on (see trolley_pose_verdict).
enum class Verdict : int32_t {
    Usable = TROLLEY_POSE_USABLE,
    Stale = TROLLEY_POSE_STALE,
    Initializing = TROLLEY_POSE_INITIALIZING,
    InputTimedOut = TROLLEY_POSE_INPUT_TIMED_OUT,
};

/// The verdict on `pose` with at most `max_age` allowed.
template <class Rep, class Period>
Verdict verdict(const trolley_Pose& pose, std::chrono::duration<Rep, Period> max_age) {
    return static_cast<Verdict>(trolley_pose_verdict(
        &pose, std::chrono::duration_cast<std::chrono::duration<double>>(max_age).count()));
}

/// "ins", "raw", "dead_reckoning" or "initializing".
inline const char* mode_name(const trolley_Pose& pose) { return trolley_pose_mode_name(pose.mode); }

}  // namespace trolley

#endif  // TROLLEY_HPP
