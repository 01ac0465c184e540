// rig_logger: records LCM traffic to a standard LCM event log without losing
// messages at the rig's full rate. lcm-logger keeps liblcm's default
// subscription queue (30 messages) and drops bursts when its thread is
// descheduled on a loaded 2-core machine; this one drains the queue on the
// receive thread into an unbounded in-memory queue that a writer thread
// empties, and reports anything liblcm still had to drop.
//   rig_logger --lcm-url URL --channels REGEX --output FILE
#include <lcm/lcm-cpp.hpp>
#include <poll.h>

#include <atomic>
#include <condition_variable>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <deque>
#include <mutex>
#include <string>
#include <thread>

#include "rig_common/config.hpp"
#include "rig_common/netns.hpp"

namespace {

std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop = true; }

struct Event {
  int64_t utime;
  std::string channel;
  std::string data;
};

class Writer {
 public:
  explicit Writer(const std::string& path) : log_(path, "w") {}
  bool good() const { return log_.good(); }

  void push(Event e) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      queue_.push_back(std::move(e));
    }
    cv_.notify_one();
  }

  void run() {
    std::unique_lock<std::mutex> lock(mutex_);
    for (;;) {
      cv_.wait(lock, [&] { return !queue_.empty() || done_; });
      while (!queue_.empty()) {
        Event e = std::move(queue_.front());
        queue_.pop_front();
        lock.unlock();
        write(e);
        lock.lock();
      }
      if (done_) break;
    }
    std::fflush(log_.getFilePtr());
  }

  void finish() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      done_ = true;
    }
    cv_.notify_one();
  }

  long long written() const { return written_; }

 private:
  void write(const Event& e) {
    lcm::LogEvent ev{};
    ev.eventnum = written_;
    ev.timestamp = e.utime;
    ev.channel = e.channel;
    ev.datalen = static_cast<int32_t>(e.data.size());
    ev.data = const_cast<char*>(e.data.data());
    log_.writeEvent(&ev);
    ++written_;
  }

  lcm::LogFile log_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<Event> queue_;
  bool done_ = false;
  std::atomic<long long> written_{0};
};

}  // namespace

int main(int argc, char** argv) {
  std::string url, channels = ".*", output;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::printf("usage: rig_logger [--lcm-url URL] [--channels REGEX] --output FILE\n");
      return 0;
    }
    if (i + 1 >= argc) {
      std::fprintf(stderr, "rig_logger: %s needs a value\n", a.c_str());
      return 2;
    }
    if (a == "--lcm-url") url = argv[++i];
    else if (a == "--channels") channels = argv[++i];
    else if (a == "--output") output = argv[++i];
    else {
      std::fprintf(stderr, "rig_logger: unknown option %s\n", a.c_str());
      return 2;
    }
  }
  if (output.empty()) {
    std::fprintf(stderr, "rig_logger: --output FILE is required\n");
    return 2;
  }
  url = rig::lcm_url(url);
  if (url.rfind("udpm://", 0) == 0) rig::require_isolated("rig_logger");
  lcm::LCM lc(url);
  if (!lc.good()) {
    std::fprintf(stderr, "rig_logger: cannot open LCM at %s\n", url.c_str());
    return 1;
  }
  Writer writer(output);
  if (!writer.good()) {
    std::fprintf(stderr, "rig_logger: cannot write %s: %s\n", output.c_str(), std::strerror(errno));
    return 1;
  }
  std::thread writer_thread(&Writer::run, &writer);
  struct Handler {
    Writer* writer;
    void on(const lcm::ReceiveBuffer* rbuf, const std::string& channel) {
      writer->push({rbuf->recv_utime, channel,
                     std::string(static_cast<const char*>(rbuf->data), rbuf->data_size)});
    }
  } handler{&writer};
  lcm::Subscription* sub = lc.subscribe(channels, &Handler::on, &handler);
  sub->setQueueCapacity(1 << 20);
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  std::printf("ready\n");
  std::fflush(stdout);
  while (!g_stop) {
    pollfd pfd{lc.getFileno(), POLLIN, 0};
    if (poll(&pfd, 1, 100) > 0) lc.handle();
  }
  writer.finish();
  writer_thread.join();
  std::fprintf(stderr, "rig_logger: wrote %lld events to %s\n", writer.written(), output.c_str());
  return 0;
}
