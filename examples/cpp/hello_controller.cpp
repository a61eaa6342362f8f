// hello_controller.cpp: a robot controller in C++ on libxtiond_client (the C header used from
// C++, wrapped in a small RAII class that throws on errors). Does what examples/c does and
// prints the same lines (tests/e2e/c_client.rs runs both).
//
//   g++ -std=c++17 -Wall hello_controller.cpp -lxtiond_client -o hello_controller
//   ./hello_controller [--prefix P] [--root DIR] [--config FILE] [--count N]
//                      [--silence-ms MS] [--get KEY] [--set KEY=VALUE]
#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <variant>
#include <vector>

#include "xtiond_client.h"

namespace xtiond {

struct Error : std::runtime_error {
    int code;
    Error(const char* what, int code)
        : std::runtime_error(std::string(what) + ": " + xtiond_result_name(code) + ": " +
                             xtiond_last_error()),
          code(code) {}
};

inline void check(const char* what, int rc) {
    if (rc < 0) throw Error(what, rc);
}

struct Gone { int state; };
struct Back {};
struct Restarted { uint32_t pid; };
using Event = std::variant<xtiond_detections_t, Gone, Back, Restarted>;

// One client; like the C handle it belongs to the thread that made it.
class Client {
  public:
    static Client open(const char* prefix, const char* root, uint32_t timeout_ms) {
        xtiond_client_t* c = nullptr;
        check("open", xtiond_open(prefix, root, timeout_ms, &c));
        return Client(c);
    }
    static Client open_config(const char* file, uint32_t timeout_ms) {
        xtiond_client_t* c = nullptr;
        check("open", xtiond_open_config(file, timeout_ms, &c));
        return Client(c);
    }

    void set_silence(uint32_t ms) { check("silence", xtiond_set_silence(c_.get(), ms)); }

    // The next event, or nothing within the timeout.
    std::optional<Event> wait(uint32_t timeout_ms) {
        auto d = std::make_unique<xtiond_detections_t>();
        int rc = xtiond_wait(c_.get(), timeout_ms, d.get());
        check("wait", rc);
        switch (rc) {
        case XTIOND_OK: return Event{*d};
        case XTIOND_GONE: {
            int state = -1;
            check("state", xtiond_daemon_state(c_.get(), &state));
            return Event{Gone{state}};
        }
        case XTIOND_BACK: return Event{Back{}};
        case XTIOND_RESTARTED: {
            uint32_t pid = 0;
            check("pid", xtiond_daemon_pid(c_.get(), &pid));
            return Event{Restarted{pid}};
        }
        default: return std::nullopt; // XTIOND_TIMEOUT
        }
    }

    std::string label_name(int32_t id) {
        char buf[XTIOND_LABEL_NAME_MAX];
        check("label name", xtiond_label_name(c_.get(), id, buf, sizeof buf));
        return buf;
    }

    xtiond_status_t status(uint32_t timeout_ms) {
        xtiond_status_t s;
        check("status", xtiond_status(c_.get(), timeout_ms, &s));
        return s;
    }

    std::string get(const std::string& key, uint32_t timeout_ms) {
        std::vector<char> buf(XTIOND_REPLY_MAX);
        check("get", xtiond_get(c_.get(), key.c_str(), timeout_ms, buf.data(), buf.size()));
        std::string v = buf.data();
        while (!v.empty() && v.back() == '\n') v.pop_back();
        return v;
    }

    // true: applied; false: refused, `reply` says why.
    bool set(const std::string& assignments, uint32_t timeout_ms, std::string& reply) {
        std::vector<char> buf(XTIOND_REPLY_MAX);
        int rc = xtiond_set(c_.get(), assignments.c_str(), timeout_ms, buf.data(), buf.size());
        reply = buf.data();
        if (rc == XTIOND_ERR_REFUSED) return false;
        check("set", rc);
        return true;
    }

  private:
    explicit Client(xtiond_client_t* c) : c_(c, &xtiond_close) {}
    std::unique_ptr<xtiond_client_t, void (*)(xtiond_client_t*)> c_;
};

} // namespace xtiond

int main(int argc, char** argv) try {
    const char *prefix = nullptr, *root = nullptr, *config = nullptr;
    std::optional<std::string> get, set;
    long count = 10, silence_ms = 0;
    for (int i = 1; i + 1 < argc; i += 2) {
        std::string a = argv[i];
        if (a == "--prefix") prefix = argv[i + 1];
        else if (a == "--root") root = argv[i + 1];
        else if (a == "--config") config = argv[i + 1];
        else if (a == "--count") count = std::stol(argv[i + 1]);
        else if (a == "--silence-ms") silence_ms = std::stol(argv[i + 1]);
        else if (a == "--get") get = argv[i + 1];
        else if (a == "--set") set = argv[i + 1];
        else { std::fprintf(stderr, "unknown argument %s\n", argv[i]); return 2; }
    }
    auto client = config ? xtiond::Client::open_config(config, 10000)
                         : xtiond::Client::open(prefix, root, 10000);
    if (silence_ms > 0) client.set_silence(static_cast<uint32_t>(silence_ms));

    auto s = client.status(5000);
    std::printf("status pid=%" PRIu32 " state=%" PRIu32 " device=%s frames_in=%" PRIu64 "\n",
                s.pid, s.device_state, reinterpret_cast<const char*>(s.device), s.frames_in);

    long received = 0;
    while (received < count) {
        auto e = client.wait(1000);
        if (!e) continue;
        if (auto* g = std::get_if<xtiond::Gone>(&*e)) {
            std::printf("event gone state=%d\n", g->state);
        } else if (std::holds_alternative<xtiond::Back>(*e)) {
            std::printf("event back\n");
        } else if (auto* r = std::get_if<xtiond::Restarted>(&*e)) {
            std::printf("event restarted pid=%" PRIu32 "\n", r->pid);
        } else {
            const auto& d = std::get<xtiond_detections_t>(*e);
            received++;
            std::printf("det seq=%" PRIu64 " frame=%" PRIu64 " objects=%" PRIu32
                        " labels_version=%" PRIu32 " layout=%" PRIu32 " out=%" PRIu32
                        " no_plane=%" PRIu32 "\n",
                        d.sequence, d.frame_index, d.num_objects, d.labels_version, d.layout,
                        d.frame, d.no_plane);
            for (uint32_t i = 0; i < d.num_objects && i < XTIOND_MAX_OBJECTS; i++) {
                const auto& o = d.objects[i];
                std::printf("obj seq=%" PRIu64 " track=%" PRIu32 " label=%s label_id=%" PRId32
                            " p=%.9g p_unknown=%.9g pos=%.9g,%.9g,%.9g yaw=%.9g"
                            " box=%.9g,%.9g,%.9g,%.9g,%.9g,%.9g\n",
                            d.sequence, o.track_id, client.label_name(o.label_id).c_str(),
                            o.label_id, o.probability, o.p_unknown, o.position[0],
                            o.position[1], o.position[2], o.yaw, o.box_min[0], o.box_min[1],
                            o.box_min[2], o.box_max[0], o.box_max[1], o.box_max[2]);
            }
        }
        std::fflush(stdout);
    }
    if (get) std::printf("get %s = %s\n", get->c_str(), client.get(*get, 5000).c_str());
    if (set) {
        std::string reply;
        if (client.set(*set, 15000, reply)) std::printf("set %s: ok\n", set->c_str());
        else std::printf("set %s: refused: %s\n", set->c_str(), reply.c_str());
    }
    return 0;
} catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
}
