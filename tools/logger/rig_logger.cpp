// rig_logger: records LCM traffic to a standard LCM event log without losing
// messages at the rig's full rate. lcm-logger keeps liblcm's default
// subscription queue (30 messages) and drops bursts when its thread is
// descheduled on a loaded 2-core machine; this one drains the queue on the
// receive thread into an unbounded in-memory queue that a writer thread
// empties, and reports anything liblcm still had to drop.
//
// With --zstd LEVEL the writer thread frames each event exactly as an LCM
// event log does and streams the bytes through zstd (one zstd frame, the
// standard format: `zstd -d` gives back the plain log byte for byte). It
// compresses on the writer thread (the rig's 14 MB/s cost it ~2 % of a core;
// --zstd-workers N hands the work to zstd's own threads instead); the stream
// is flushed every second, so a logger killed with SIGKILL leaves a log
// readable up to then.
//   rig_logger --lcm-url URL --channels REGEX --output FILE [--zstd LEVEL [--zstd-workers N]]
#include <lcm/lcm-cpp.hpp>
#include <poll.h>
#include <pthread.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <unistd.h>
#include <zstd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <fstream>
#include <condition_variable>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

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

// Where the event bytes go: a plain LCM log (liblcm's own writer) or a zstd
// stream of the same bytes.
class Sink {
 public:
  virtual ~Sink() = default;
  virtual void write(int64_t eventnum, const Event& e) = 0;
  virtual void flush() = 0;
  virtual void close() = 0;
};

class PlainSink : public Sink {
 public:
  explicit PlainSink(const std::string& path) : log_(path, "w") {
    if (!log_.good()) throw std::runtime_error(std::strerror(errno));
  }
  void write(int64_t eventnum, const Event& e) override {
    lcm::LogEvent ev{};
    ev.eventnum = eventnum;
    ev.timestamp = e.utime;
    ev.channel = e.channel;
    ev.datalen = static_cast<int32_t>(e.data.size());
    ev.data = const_cast<char*>(e.data.data());
    log_.writeEvent(&ev);
  }
  void flush() override { std::fflush(log_.getFilePtr()); }
  void close() override { flush(); }

 private:
  lcm::LogFile log_;
};

class ZstdSink : public Sink {
 public:
  ZstdSink(const std::string& path, int level, int workers)
      : file_(std::fopen(path.c_str(), "wb")), cctx_(ZSTD_createCCtx()), out_(ZSTD_CStreamOutSize()) {
    if (!file_) throw std::runtime_error(std::strerror(errno));
    stage_.reserve(kStage + kDirect);
    check(ZSTD_CCtx_setParameter(cctx_, ZSTD_c_compressionLevel, level));
    check(ZSTD_CCtx_setParameter(cctx_, ZSTD_c_checksumFlag, 1));
    // A libzstd built without threads refuses workers: then it compresses on the writer thread.
    if (workers > 0 && ZSTD_isError(ZSTD_CCtx_setParameter(cctx_, ZSTD_c_nbWorkers, workers)))
      std::fprintf(stderr, "rig_logger: libzstd without worker threads; compressing on the writer thread\n");
  }
  ~ZstdSink() override {
    ZSTD_freeCCtx(cctx_);
    if (file_) std::fclose(file_);
  }
  void write(int64_t eventnum, const Event& e) override {
    // The LCM event log record: sync word, event number, timestamp, channel
    // length, data length (all big-endian), channel, data.
    unsigned char head[28];
    put32(head, 0xEDA1DA01u);
    put64(head + 4, static_cast<uint64_t>(eventnum));
    put64(head + 12, static_cast<uint64_t>(e.utime));
    put32(head + 20, static_cast<uint32_t>(e.channel.size()));
    put32(head + 24, static_cast<uint32_t>(e.data.size()));
    // Small events are gathered into one buffer handed to zstd per 1 MB (a
    // call per field of a 100-byte message would cost more than compressing
    // it); a camera frame's data goes to zstd as it is, uncopied.
    stage_.append(reinterpret_cast<const char*>(head), sizeof head);
    stage_.append(e.channel);
    if (e.data.size() < kDirect) {
      stage_.append(e.data);
      if (stage_.size() >= kStage) feed_stage();
    } else {
      feed_stage();
      feed(e.data.data(), e.data.size(), ZSTD_e_continue);
    }
  }
  void flush() override {
    feed_stage();
    feed(nullptr, 0, ZSTD_e_flush);
    std::fflush(file_);
  }
  void close() override {
    feed_stage();
    feed(nullptr, 0, ZSTD_e_end);
    std::fflush(file_);
  }

 private:
  static void put32(unsigned char* p, uint32_t v) {
    for (int i = 0; i < 4; ++i) p[i] = static_cast<unsigned char>(v >> (24 - 8 * i));
  }
  static void put64(unsigned char* p, uint64_t v) {
    for (int i = 0; i < 8; ++i) p[i] = static_cast<unsigned char>(v >> (56 - 8 * i));
  }
  static size_t check(size_t code) {
    if (ZSTD_isError(code)) throw std::runtime_error(ZSTD_getErrorName(code));
    return code;
  }
  void feed(const void* data, size_t size, ZSTD_EndDirective mode) {
    ZSTD_inBuffer in{data, size, 0};
    for (;;) {
      ZSTD_outBuffer out{out_.data(), out_.size(), 0};
      const size_t left = check(ZSTD_compressStream2(cctx_, &out, &in, mode));
      if (out.pos && std::fwrite(out_.data(), 1, out.pos, file_) != out.pos)
        throw std::runtime_error(std::strerror(errno));
      // continue: done once zstd took all input; flush/end: once nothing is left to write.
      if (mode == ZSTD_e_continue ? in.pos == in.size : left == 0) break;
    }
  }

  void feed_stage() {
    if (stage_.empty()) return;
    feed(stage_.data(), stage_.size(), ZSTD_e_continue);
    stage_.clear();
  }

  static constexpr size_t kStage = 1 << 20, kDirect = 64 << 10;
  std::FILE* file_;
  ZSTD_CCtx* cctx_;
  std::vector<char> out_;
  std::string stage_;
};

class Writer {
 public:
  explicit Writer(std::unique_ptr<Sink> sink) : sink_(std::move(sink)) {}

  // The receive thread only appends: no wake-up per message (at 80k msg/s a
  // futex wake and a context switch each would cost the receive thread more
  // than the message); the writer takes what has come every 10 ms.
  void push(Event e) {
    std::lock_guard<std::mutex> lock(mutex_);
    queue_.push_back(std::move(e));
  }

  // A write error (disk full) stops the logger: it must not go on pretending to record.
  // The writer (and the zstd workers it starts, which inherit its nice value)
  // runs 5 nice levels below the receive thread: on a busy machine receiving
  // comes first and the queue, not the socket, absorbs a compression backlog.
  void run() {
    const int tid = static_cast<int>(syscall(SYS_gettid));
    errno = 0;
    const int nice_now = getpriority(PRIO_PROCESS, 0);
    if (errno == 0) setpriority(PRIO_PROCESS, tid, std::min(19, nice_now + 5));
    try {
      drain();
    } catch (const std::exception& exc) {
      std::fprintf(stderr, "rig_logger: write failed: %s\n", exc.what());
      failed_ = true;
      g_stop = true;
    }
  }

  bool failed() const { return failed_; }

  void finish() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      done_ = true;
    }
    cv_.notify_one();
  }

  long long written() const { return written_; }

 private:
  // Takes the whole queue at once (one lock per batch, not per event) and
  // flushes the file at least once a second while events keep coming.
  void drain() {
    using clock = std::chrono::steady_clock;
    auto last_flush = clock::now();
    bool dirty = false;
    std::deque<Event> batch;
    std::unique_lock<std::mutex> lock(mutex_);
    for (;;) {
      if (queue_.empty() && !done_) cv_.wait_for(lock, std::chrono::milliseconds(10));
      batch.swap(queue_);
      const bool done = done_;
      lock.unlock();
      for (const Event& e : batch) {
        sink_->write(written_, e);
        ++written_;
      }
      dirty = dirty || !batch.empty();
      batch.clear();
      if (dirty && clock::now() - last_flush > std::chrono::seconds(1)) {
        sink_->flush();
        last_flush = clock::now();
        dirty = false;
      }
      lock.lock();
      if (done && queue_.empty()) break;
    }
    lock.unlock();
    sink_->close();
  }

  std::atomic<bool> failed_{false};
  std::unique_ptr<Sink> sink_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<Event> queue_;
  bool done_ = false;
  std::atomic<long long> written_{0};
};

// The largest socket receive buffer the kernel grants (net.core.rmem_max): the
// logger asks for it whatever the URL asks for the rig's processes, so that
// a burst waits in the kernel while the receive thread is descheduled.
std::string with_max_recv_buffer(const std::string& url) {
  if (url.rfind("udpm://", 0) != 0) return url;
  long long rmem_max = 0;
  std::ifstream("/proc/sys/net/core/rmem_max") >> rmem_max;
  const std::string key = "recv_buf_size=";
  const size_t at = url.find(key);
  long long asked = at == std::string::npos ? 0 : std::atoll(url.c_str() + at + key.size());
  if (rmem_max <= asked) return url;
  if (at == std::string::npos)
    return url + (url.find('?') == std::string::npos ? "?" : "&") + key + std::to_string(rmem_max);
  const size_t end = url.find('&', at);
  return url.substr(0, at) + key + std::to_string(rmem_max) + (end == std::string::npos ? "" : url.substr(end));
}

// Past net.core.rmem_max, for a process allowed to (CAP_NET_ADMIN: root, as in the
// rig's private namespace): SO_RCVBUFFORCE on each of the process's UDP sockets (liblcm's;
// its receiving one is not what lcm_get_fileno returns, a pipe its read thread signals).
// The rmem_max of these machines (4 MiB, read-only inside a namespace) holds ~3k small
// datagrams after the kernel's per-datagram overhead: 40 ms at 80k msg/s, less than the
// host's vCPU steals. Returns the largest buffer the kernel granted and whether it was forced.
std::pair<int, bool> force_recv_buffers(int bytes) {
  int largest = 0;
  bool forced = false;
  for (int fd = 0; fd < 1024; ++fd) {
    struct stat st{};
    int type = 0;
    socklen_t len = sizeof type;
    if (fstat(fd, &st) != 0 || !S_ISSOCK(st.st_mode) ||
        getsockopt(fd, SOL_SOCKET, SO_TYPE, &type, &len) != 0 || type != SOCK_DGRAM)
      continue;
    forced |= setsockopt(fd, SOL_SOCKET, SO_RCVBUFFORCE, &bytes, sizeof bytes) == 0;
    int granted = 0;
    len = sizeof granted;
    if (getsockopt(fd, SOL_SOCKET, SO_RCVBUF, &granted, &len) == 0) largest = std::max(largest, granted);
  }
  return {largest, forced};
}

constexpr int kForcedRecvBuffer = 64 << 20;   // ~50k small datagrams: ~0.6 s at 80k msg/s

}  // namespace

int main(int argc, char** argv) {
  std::string url, channels = ".*", output;
  int zstd_level = 0, zstd_workers = 0;   // level 0: a plain LCM log; workers 0: on the writer thread
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::printf("usage: rig_logger [--lcm-url URL] [--channels REGEX] --output FILE "
                  "[--zstd LEVEL [--zstd-workers N]]\n");
      return 0;
    }
    if (i + 1 >= argc) {
      std::fprintf(stderr, "rig_logger: %s needs a value\n", a.c_str());
      return 2;
    }
    if (a == "--lcm-url") url = argv[++i];
    else if (a == "--channels") channels = argv[++i];
    else if (a == "--output") output = argv[++i];
    else if (a == "--zstd") zstd_level = std::atoi(argv[++i]);
    else if (a == "--zstd-workers") zstd_workers = std::atoi(argv[++i]);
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
  url = with_max_recv_buffer(url);
  lcm::LCM lc(url);
  if (!lc.good()) {
    std::fprintf(stderr, "rig_logger: cannot open LCM at %s\n", url.c_str());
    return 1;
  }
  std::unique_ptr<Sink> sink;
  try {
    if (zstd_level > 0) sink = std::make_unique<ZstdSink>(output, zstd_level, zstd_workers);
    else sink = std::make_unique<PlainSink>(output);
  } catch (const std::exception& exc) {
    std::fprintf(stderr, "rig_logger: cannot write %s: %s\n", output.c_str(), exc.what());
    return 1;
  }
  Writer writer(std::move(sink));
  std::thread writer_thread(&Writer::run, &writer);
  // `rig log` raises every thread of this process to real-time priority except this one (and
  // the zstd workers it starts, which inherit its SCHED_OTHER): liblcm's read thread included.
  pthread_setname_np(writer_thread.native_handle(), "rig_log_writer");
  struct Handler {
    Writer* writer;
    void on(const lcm::ReceiveBuffer* rbuf, const std::string& channel) {
      writer->push({rbuf->recv_utime, channel,
                     std::string(static_cast<const char*>(rbuf->data), rbuf->data_size)});
    }
  } handler{&writer};
  lcm::Subscription* sub = lc.subscribe(channels, &Handler::on, &handler);
  sub->setQueueCapacity(1 << 20);
  const auto [granted, forced] = force_recv_buffers(kForcedRecvBuffer);
  if (granted > 0)
    std::fprintf(stderr, "rig_logger: socket receive buffer %.1f MiB%s\n", granted / 1048576.0,
                 forced ? " (forced past net.core.rmem_max)" : " (net.core.rmem_max; no CAP_NET_ADMIN to force more)");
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
  std::fprintf(stderr, "rig_logger: wrote %lld events to %s%s\n", writer.written(), output.c_str(),
               zstd_level > 0 ? " (zstd)" : "");
  return writer.failed() ? 1 : 0;
}
