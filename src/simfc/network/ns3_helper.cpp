// simfc's ns-3 co-simulation helper, compiled at start-up by cppyy.cppdef (see ns3.py).
//
// It owns everything ns-3 calls back into (sockets, trace sinks, scheduled sends), so Python
// never hands ns-3 a Python callable: Python only calls the plain methods below, with numpy
// arrays for the per-message data, between chunks of Simulator::Run().
//
// Per packet all work stays here: Submit() schedules one socket send per message copy at its
// send time; OnRecv() reads msg_id from the payload's first 8 bytes (little-endian int64),
// checks it against the receptions Python declared with Expect(), takes the last hop's
// transmitter and signal power from the MonitorSnifferRx trace of the receiving device's PHY
// (the data frame that carried the packet, sniffed in the same event), and buffers the row.
// Python drains the buffer after each chunk with TakeRx().

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <deque>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <unordered_map>
#include <vector>

namespace simfc_ns3
{

using namespace ns3;

constexpr int kKinds = 9; // MsgKind values 0..8 (1..8 used)

struct Params
{
    uint32_t seed = 1;
    uint64_t run = 1;
    double exponent = 2.0;         // log-distance exponent q
    double txPower24 = 20.0;       // dBm
    double txPower5 = 20.0;        // dBm
    double refLoss24 = 40.0;       // dB at 1 m
    double refLoss5 = 46.0;        // dB at 1 m
    double shadowSigma = 0.0;      // dB, 0: no RandomPropagationLossModel
    double noiseFigure = 7.0;      // dB
    double ccaSensitivity = -82.0; // dBm, also the preamble-detection minimum RSSI
    double rxSensitivity = -101.0; // dBm
    std::string mode24 = "ErpOfdmRate6Mbps";
    std::string mode5 = "OfdmRate6Mbps";
    int backboneChannel = 1;
    uint32_t retryLimit = 7;       // transmission attempts (dot11ShortRetryLimit)
    uint32_t cwMin = 15;
    uint32_t queuePackets = 50;
    double helloS = 2.0;
    double tcS = 5.0;
    double arpDeadS = 1.0;
    uint16_t port = 5005;
    int64_t expireNs = 30000000000LL;
};

struct Key
{
    int64_t msg;
    int64_t dst;

    bool operator==(const Key& o) const
    {
        return msg == o.msg && dst == o.dst;
    }
};

struct KeyHash
{
    size_t operator()(const Key& k) const
    {
        return std::hash<int64_t>()(k.msg * 1000003LL + k.dst);
    }
};

struct Expect
{
    int64_t src;
    int32_t kind;
    int64_t tSent;
};

class Net;

struct DevCtx
{
    Net* net;
    int node;
    int64_t lastNs = -1; // time of the last data frame sniffed on this device's PHY
    int lastHop = -1;    // its transmitter (UAV index, -1 unknown)
    double lastRss = 0;  // its signal power (dBm)
};

inline int
KindIndex(int64_t kind)
{
    return (kind >= 0 && kind < kKinds) ? static_cast<int>(kind) : 0;
}

// ns-3's own error model as [[faults.link]] message loss (issue 12): the receive error model
// of a device's PHY (WifiPhy::SetPostReceptionErrorModel), applied only to the frames that
// carry a simfc message (IPv4, UDP, to the simfc port): beacons, ACKs, ARP and OLSR are
// untouched, so a lossy link loses messages, not its association or its routes. Each inner
// model is one entry's RateErrorModel (its window: Enable/Disable scheduled); a frame is lost
// if any enabled inner model corrupts it (each draws, so each keeps its own stream).
class MessageErrorModel : public ErrorModel
{
  public:
    static TypeId GetTypeId()
    {
        static TypeId tid = TypeId("ns3::SimfcMessageErrorModel")
                                .SetParent<ErrorModel>()
                                .SetGroupName("Network")
                                .AddConstructor<MessageErrorModel>();
        return tid;
    }

    uint16_t port = 0;
    std::vector<Ptr<ErrorModel>> inner;
    int64_t corrupted = 0; // frames carrying a message it dropped
    int64_t seen = 0;      // frames offered to it
    int64_t messages = 0;  // of them, frames carrying a message

  private:
    bool DoCorrupt(Ptr<Packet> pkt) override
    {
        ++seen;
        if (!CarriesMessage(pkt))
        {
            return false;
        }
        ++messages;
        bool lost = false;
        for (const Ptr<ErrorModel>& m : inner)
        {
            lost = m->IsCorrupt(pkt) || lost;
        }
        corrupted += lost ? 1 : 0;
        return lost;
    }

    void DoReset() override
    {
        for (const Ptr<ErrorModel>& m : inner)
        {
            m->Reset();
        }
    }

    // The model is handed the received MPDU without its MAC header in ns-3.44 (from the
    // LLC/SNAP header on); a MAC header in front is skipped as well.
    bool CarriesMessage(Ptr<Packet> pkt) const
    {
        Ptr<Packet> q = pkt->Copy();
        if (!AtSnap(q))
        {
            if (q->GetSize() < 24)
            {
                return false;
            }
            WifiMacHeader mac;
            q->RemoveHeader(mac);
            if (!mac.IsData() || !AtSnap(q))
            {
                return false;
            }
        }
        LlcSnapHeader llc;
        q->RemoveHeader(llc);
        if (llc.GetType() != 0x0800 || q->GetSize() < 28)
        {
            return false;
        }
        Ipv4Header ip;
        q->RemoveHeader(ip);
        if (ip.GetProtocol() != UdpL4Protocol::PROT_NUMBER)
        {
            return false;
        }
        UdpHeader udp;
        q->RemoveHeader(udp);
        return udp.GetDestinationPort() == port;
    }

    static bool AtSnap(Ptr<Packet> q)
    {
        uint8_t head[3] = {};
        if (q->GetSize() < 8)
        {
            return false;
        }
        q->CopyData(head, 3);
        return head[0] == 0xAA && head[1] == 0xAA && head[2] == 0x03;
    }
};

class Net
{
  public:
    Params p;

    void Build(int n,
               const int64_t* parent,
               const int64_t* backbone,
               const int64_t* apChannel,
               const int64_t* upAddr,
               const int64_t* upMask,
               const int64_t* apAddr,
               const int64_t* apMask)
    {
        m_n = n;
        RngSeedManager::SetSeed(p.seed);
        RngSeedManager::SetRun(p.run);
        RngSeedManager::ResetNextStreamIndex();
        Mac48Address::ResetAllocationIndex();
        Config::SetDefault("ns3::WifiMacQueue::MaxSize",
                           StringValue(std::to_string(p.queuePackets) + "p"));
        Config::SetDefault("ns3::ArpCache::PendingQueueSize", UintegerValue(p.queuePackets));
        Config::SetDefault("ns3::ArpCache::DeadTimeout", TimeValue(Seconds(p.arpDeadS)));
        Config::SetDefault("ns3::ThresholdPreambleDetectionModel::MinimumRssi",
                           DoubleValue(p.ccaSensitivity));

        m_nodes.Create(n);
        m_nodeIndex.clear();
        for (int i = 0; i < n; ++i)
        {
            m_nodeIndex[m_nodes.Get(i)->GetId()] = i;
        }
        MobilityHelper mobility;
        mobility.SetMobilityModel("ns3::ConstantVelocityMobilityModel");
        mobility.Install(m_nodes);
        for (int i = 0; i < n; ++i)
        {
            m_mob.push_back(m_nodes.Get(i)->GetObject<ConstantVelocityMobilityModel>());
        }

        // devices: uplink (backbone ad hoc, or station of the leader's AP), then own AP
        m_up.assign(n, nullptr);
        m_ap.assign(n, nullptr);
        NodeContainer bb;
        for (int i = 0; i < n; ++i)
        {
            if (backbone[i])
            {
                bb.Add(m_nodes.Get(i));
            }
        }
        if (bb.GetN() > 0)
        {
            Ptr<YansWifiChannel> ch = MakeChannel(p.refLoss24);
            NetDeviceContainer d = InstallDevices(bb, ch, p.backboneChannel, false, "", 0);
            for (uint32_t k = 0; k < d.GetN(); ++k)
            {
                m_up[m_nodeIndex[d.Get(k)->GetNode()->GetId()]] =
                    DynamicCast<WifiNetDevice>(d.Get(k));
            }
        }
        std::map<int64_t, Ptr<YansWifiChannel>> channels5;
        for (int j = 0; j < n; ++j)
        {
            if (apChannel[j] < 0)
            {
                continue;
            }
            int64_t c = apChannel[j];
            if (channels5.find(c) == channels5.end())
            {
                channels5[c] = MakeChannel(p.refLoss5);
            }
            std::string ssid = "simfc-" + std::to_string(j);
            NodeContainer apNode(m_nodes.Get(j));
            NetDeviceContainer a = InstallDevices(apNode, channels5[c], c, true, ssid, 1);
            m_ap[j] = DynamicCast<WifiNetDevice>(a.Get(0));
            NodeContainer sta;
            for (int i = 0; i < n; ++i)
            {
                if (!backbone[i] && parent[i] == j)
                {
                    sta.Add(m_nodes.Get(i));
                }
            }
            NetDeviceContainer s = InstallDevices(sta, channels5[c], c, true, ssid, 2);
            for (uint32_t k = 0; k < s.GetN(); ++k)
            {
                m_up[m_nodeIndex[s.Get(k)->GetNode()->GetId()]] =
                    DynamicCast<WifiNetDevice>(s.Get(k));
            }
        }

        // internet stacks: OLSR (+ static) on the backbone, static routing elsewhere
        OlsrHelper olsr;
        olsr.Set("HelloInterval", TimeValue(Seconds(p.helloS)));
        olsr.Set("TcInterval", TimeValue(Seconds(p.tcS)));
        olsr.Set("HnaInterval", TimeValue(Seconds(p.tcS)));
        olsr.Set("MidInterval", TimeValue(Seconds(p.tcS)));
        NodeContainer others;
        for (int i = 0; i < n; ++i)
        {
            if (backbone[i] && m_ap[i])
            {
                olsr.ExcludeInterface(m_nodes.Get(i), 2); // interface 2 is the AP
            }
            if (!backbone[i])
            {
                others.Add(m_nodes.Get(i));
            }
        }
        Ipv4StaticRoutingHelper staticRouting;
        Ipv4ListRoutingHelper list;
        list.Add(staticRouting, 0);
        list.Add(olsr, 10);
        InternetStackHelper bbStack;
        bbStack.SetRoutingHelper(list);
        bbStack.SetIpv6StackInstall(false);
        bbStack.Install(bb);
        InternetStackHelper stack;
        stack.SetRoutingHelper(staticRouting);
        stack.SetIpv6StackInstall(false);
        stack.Install(others);

        // interfaces by hand (no Ipv4AddressHelper: that would put a queue disc in front of
        // the MAC queue, whose size is then the one queue a packet waits in)
        for (int i = 0; i < n; ++i)
        {
            Ptr<Ipv4> ipv4 = m_nodes.Get(i)->GetObject<Ipv4>();
            if (m_up[i])
            {
                AddIface(ipv4, m_up[i], upAddr[i], upMask[i]); // interface 1
            }
            if (m_ap[i])
            {
                AddIface(ipv4, m_ap[i], apAddr[i], apMask[i]); // interface 2
            }
        }

        // sniffers, per device
        m_mac.clear();
        for (int i = 0; i < n; ++i)
        {
            for (Ptr<WifiNetDevice> d : {m_up[i], m_ap[i]})
            {
                if (!d)
                {
                    continue;
                }
                m_mac[d->GetMac()->GetAddress()] = i;
                auto ctx = std::make_unique<DevCtx>();
                ctx->net = this;
                ctx->node = i;
                d->GetPhy()->TraceConnectWithoutContext("MonitorSnifferRx",
                                                        MakeBoundCallback(&Net::Sniff, ctx.get()));
                d->GetPhy()->TraceConnectWithoutContext(
                    "PhyTxBegin",
                    MakeBoundCallback(&Net::OnPhyTx, &m_phyTx[d == m_ap[i] || !backbone[i]]));
                d->GetMac()->TraceConnectWithoutContext("DroppedMpdu",
                                                        MakeCallback(&Net::OnMacDrop, this));
                m_devCtx[{i, static_cast<int>(d->GetIfIndex())}] = ctx.get();
                m_ctxStore.push_back(std::move(ctx));
            }
        }

        // counters: IPv4 and ARP drops, OLSR packets
        for (int i = 0; i < n; ++i)
        {
            Ptr<Node> node = m_nodes.Get(i);
            node->GetObject<Ipv4L3Protocol>()->TraceConnectWithoutContext(
                "Drop",
                MakeCallback(&Net::OnIpDrop, this));
            Ptr<ArpL3Protocol> arp = node->GetObject<ArpL3Protocol>();
            if (arp)
            {
                arp->TraceConnectWithoutContext("Drop", MakeCallback(&Net::OnArpDrop, this));
            }
            if (backbone[i])
            {
                Ptr<olsr::RoutingProtocol> proto = Olsr(i);
                if (proto)
                {
                    proto->TraceConnectWithoutContext("Tx", MakeCallback(&Net::OnOlsrTx, this));
                }
            }
        }

        // one UDP socket per UAV: sends every message copy, receives on every interface
        for (int i = 0; i < n; ++i)
        {
            Ptr<Socket> s = Socket::CreateSocket(m_nodes.Get(i), UdpSocketFactory::GetTypeId());
            s->Bind(InetSocketAddress(Ipv4Address::GetAny(), p.port).ConvertTo());
            s->SetAllowBroadcast(true);
            s->SetRecvPktInfo(true);
            s->SetRecvCallback(MakeCallback(&Net::OnRecv, this));
            m_sock.push_back(s);
        }
    }

    void AddRoutes(int k,
                   const int64_t* node,
                   const int64_t* net,
                   const int64_t* mask,
                   const int64_t* gw,
                   const int64_t* iface)
    {
        Ipv4StaticRoutingHelper helper;
        for (int r = 0; r < k; ++r)
        {
            Ptr<Ipv4> ipv4 = m_nodes.Get(node[r])->GetObject<Ipv4>();
            Ptr<Ipv4StaticRouting> table = helper.GetStaticRouting(ipv4);
            table->AddNetworkRouteTo(Ipv4Address(static_cast<uint32_t>(net[r])),
                                     Ipv4Mask(static_cast<uint32_t>(mask[r])),
                                     Ipv4Address(static_cast<uint32_t>(gw[r])),
                                     static_cast<uint32_t>(iface[r]));
        }
    }

    void AddHna(int k, const int64_t* node, const int64_t* net, const int64_t* mask)
    {
        for (int r = 0; r < k; ++r)
        {
            Ptr<olsr::RoutingProtocol> proto = Olsr(static_cast<int>(node[r]));
            if (proto)
            {
                proto->AddHostNetworkAssociation(Ipv4Address(static_cast<uint32_t>(net[r])),
                                                 Ipv4Mask(static_cast<uint32_t>(mask[r])));
            }
        }
    }

    void SetMotion(int n, const double* pos, const double* vel)
    {
        for (int i = 0; i < n && i < m_n; ++i)
        {
            m_mob[i]->SetPosition(Vector(pos[3 * i], pos[3 * i + 1], pos[3 * i + 2]));
            m_mob[i]->SetVelocity(Vector(vel[3 * i], vel[3 * i + 1], vel[3 * i + 2]));
        }
    }

    // Receptions Python will accept: (msg_id, dst) pairs, with their sender, kind, send time.
    void ExpectRx(int k,
                  const int64_t* msg,
                  const int64_t* dst,
                  const int64_t* src,
                  const int64_t* kind,
                  const int64_t* tNs)
    {
        for (int r = 0; r < k; ++r)
        {
            Key key{msg[r], dst[r]};
            m_expect[key] = Expect{src[r], static_cast<int32_t>(kind[r]), tNs[r]};
            m_expiry.emplace_back(tNs[r], key);
            m_requested[KindIndex(kind[r])]++;
        }
    }

    // One socket send per row at its time (absolute ns-3 time, ns).
    void Submit(int k,
                const int64_t* tNs,
                const int64_t* src,
                const int64_t* dstAddr,
                const int64_t* size,
                const int64_t* msg,
                const int64_t* kind)
    {
        int64_t now = Simulator::Now().GetNanoSeconds();
        for (int r = 0; r < k; ++r)
        {
            int64_t delay = std::max<int64_t>(0, tNs[r] - now);
            Simulator::Schedule(NanoSeconds(delay),
                                &Net::DoSend,
                                this,
                                static_cast<int>(src[r]),
                                static_cast<uint32_t>(dstAddr[r]),
                                static_cast<uint32_t>(std::max<int64_t>(size[r], 8)),
                                msg[r],
                                KindIndex(kind[r]));
        }
    }

    void RunUntil(int64_t tNs)
    {
        Time now = Simulator::Now();
        if (tNs > now.GetNanoSeconds())
        {
            Simulator::Stop(NanoSeconds(tNs) - now);
            Simulator::Run();
        }
        Expire(Simulator::Now().GetNanoSeconds() - p.expireNs);
    }

    int64_t NowNs() const
    {
        return Simulator::Now().GetNanoSeconds();
    }

    int64_t RxCount() const
    {
        return static_cast<int64_t>(m_rxMsg.size());
    }

    void TakeRx(int64_t* msg, int64_t* dst, int64_t* tNs, int64_t* hop, double* rss, int64_t* src)
    {
        std::copy(m_rxMsg.begin(), m_rxMsg.end(), msg);
        std::copy(m_rxDst.begin(), m_rxDst.end(), dst);
        std::copy(m_rxT.begin(), m_rxT.end(), tNs);
        std::copy(m_rxHop.begin(), m_rxHop.end(), hop);
        std::copy(m_rxRss.begin(), m_rxRss.end(), rss);
        std::copy(m_rxSrc.begin(), m_rxSrc.end(), src);
        m_rxMsg.clear();
        m_rxDst.clear();
        m_rxT.clear();
        m_rxHop.clear();
        m_rxRss.clear();
        m_rxSrc.clear();
    }

    // One [[faults.link]] entry on ns-3's own RateErrorModel: frames carrying a message are
    // lost with probability `rate` at the receivers `nodes` (their uplink and AP devices; only
    // those tuned to one of `chans` when nCh > 0), from `fromNs` to `untilNs` (-1: the end),
    // with the model's random stream `stream` (RateErrorModel::AssignStreams).
    void AddLoss(double rate,
                 int64_t fromNs,
                 int64_t untilNs,
                 int64_t stream,
                 int nNodes,
                 const int64_t* nodes,
                 int nCh,
                 const int64_t* chans)
    {
        Ptr<RateErrorModel> em = CreateObject<RateErrorModel>();
        em->SetUnit(RateErrorModel::ERROR_UNIT_PACKET);
        em->SetRate(rate);
        em->AssignStreams(stream);
        em->Disable();
        Simulator::Schedule(NanoSeconds(fromNs) - Simulator::Now(), &ErrorModel::Enable, em);
        if (untilNs >= 0)
        {
            Simulator::Schedule(NanoSeconds(untilNs) - Simulator::Now(),
                                &ErrorModel::Disable,
                                em);
        }
        for (int k = 0; k < nNodes; ++k)
        {
            int i = static_cast<int>(nodes[k]);
            for (Ptr<WifiNetDevice> d : {m_up[i], m_ap[i]})
            {
                if (!d)
                {
                    continue;
                }
                int64_t number = d->GetPhy()->GetChannelNumber();
                if (nCh > 0 && std::find(chans, chans + nCh, number) == chans + nCh)
                {
                    continue;
                }
                auto it = m_loss.find(d);
                if (it == m_loss.end())
                {
                    Ptr<MessageErrorModel> m = CreateObject<MessageErrorModel>();
                    m->port = static_cast<uint16_t>(p.port);
                    d->GetPhy()->SetPostReceptionErrorModel(m);
                    it = m_loss.emplace(d, m).first;
                }
                it->second->inner.push_back(em);
            }
        }
    }

    // The error models of AddLoss: frames carrying a message they dropped (what = 0), frames
    // they saw (1), of them frames carrying a message (2); devices with one (3).
    int64_t LossCount(int what) const
    {
        int64_t total = 0;
        for (const auto& [dev, m] : m_loss)
        {
            total += what == 0 ? m->corrupted : what == 1 ? m->seen : what == 2 ? m->messages : 1;
        }
        return total;
    }

    // Counters as "name value" lines (kinds as name.kind).
    std::string Stats() const
    {
        std::ostringstream o;
        for (int k = 0; k < kKinds; ++k)
        {
            o << "requested." << k << " " << m_requested[k] << "\n";
            o << "packets_sent." << k << " " << m_sent[k] << "\n";
            o << "no_route_at_source." << k << " " << m_sendErr[k] << "\n";
            o << "received." << k << " " << m_received[k] << "\n";
            o << "lost." << k << " " << m_lost[k] << "\n";
        }
        o << "pending " << m_expect.size() << "\n";
        o << "unexpected " << m_unexpected << "\n";
        o << "rss_fallback " << m_fallback << "\n";
        o << "olsr_packets " << m_olsrPackets << "\n";
        o << "olsr_bytes " << m_olsrBytes << "\n";
        o << "olsr_messages " << m_olsrMessages << "\n";
        o << "arp_drops " << m_arpDrops << "\n";
        o << "frames_2g4 " << m_phyTx[0] << "\n";
        o << "frames_5g " << m_phyTx[1] << "\n";
        o << "events " << Simulator::GetEventCount() << "\n";
        o << "loss_model_drops " << LossCount(0) << "\n";
        o << "loss_model_frames " << LossCount(1) << "\n";
        o << "loss_model_messages " << LossCount(2) << "\n";
        o << "loss_model_devices " << LossCount(3) << "\n";
        for (const auto& [reason, count] : m_ipDrops)
        {
            o << "ip_drop." << reason << " " << count << "\n";
        }
        for (const auto& [reason, count] : m_macDrops)
        {
            o << "mac_drop." << reason << " " << count << "\n";
        }
        return o.str();
    }

    // Number of backbone routes OLSR knows at node i (a test and debugging aid).
    int64_t OlsrRoutes(int i)
    {
        Ptr<olsr::RoutingProtocol> proto = Olsr(i);
        return proto ? static_cast<int64_t>(proto->GetRoutingTableEntries().size()) : -1;
    }

    // Whether the station of UAV i is associated with its AP (true for the backbone).
    bool Associated(int i)
    {
        if (!m_up[i])
        {
            return false;
        }
        Ptr<StaWifiMac> sta = DynamicCast<StaWifiMac>(m_up[i]->GetMac());
        return sta ? sta->IsAssociated() : true;
    }

  private:
    int m_n = 0;
    NodeContainer m_nodes;
    std::map<uint32_t, int> m_nodeIndex;
    std::vector<Ptr<ConstantVelocityMobilityModel>> m_mob;
    std::vector<Ptr<WifiNetDevice>> m_up;
    std::vector<Ptr<WifiNetDevice>> m_ap;
    std::vector<Ptr<Socket>> m_sock;
    std::map<Mac48Address, int> m_mac;
    std::map<std::pair<int, int>, DevCtx*> m_devCtx;
    std::vector<std::unique_ptr<DevCtx>> m_ctxStore;
    std::vector<uint8_t> m_buf;

    std::unordered_map<Key, Expect, KeyHash> m_expect;
    std::deque<std::pair<int64_t, Key>> m_expiry;

    std::vector<int64_t> m_rxMsg, m_rxDst, m_rxT, m_rxHop, m_rxSrc;
    std::vector<double> m_rxRss;

    int64_t m_requested[kKinds] = {};
    int64_t m_sent[kKinds] = {};
    int64_t m_sendErr[kKinds] = {};
    int64_t m_received[kKinds] = {};
    int64_t m_lost[kKinds] = {};
    int64_t m_unexpected = 0;
    int64_t m_fallback = 0;
    int64_t m_olsrPackets = 0;
    int64_t m_olsrBytes = 0;
    int64_t m_olsrMessages = 0;
    int64_t m_arpDrops = 0;
    std::map<Ptr<WifiNetDevice>, Ptr<MessageErrorModel>> m_loss;
    int64_t m_phyTx[2] = {}; // frames put on the air: 2.4 GHz, 5 GHz
    std::map<std::string, int64_t> m_ipDrops;
    std::map<std::string, int64_t> m_macDrops;

    Ptr<YansWifiChannel> MakeChannel(double refLoss)
    {
        YansWifiChannelHelper helper;
        helper.SetPropagationDelay("ns3::ConstantSpeedPropagationDelayModel");
        helper.AddPropagationLoss("ns3::LogDistancePropagationLossModel",
                                  "Exponent",
                                  DoubleValue(p.exponent),
                                  "ReferenceDistance",
                                  DoubleValue(1.0),
                                  "ReferenceLoss",
                                  DoubleValue(refLoss));
        if (p.shadowSigma > 0)
        {
            Ptr<NormalRandomVariable> w = CreateObject<NormalRandomVariable>();
            w->SetAttribute("Mean", DoubleValue(0.0));
            w->SetAttribute("Variance", DoubleValue(p.shadowSigma * p.shadowSigma));
            w->SetAttribute("Bound", DoubleValue(6.0 * p.shadowSigma));
            helper.AddPropagationLoss("ns3::RandomPropagationLossModel",
                                      "Variable",
                                      PointerValue(w));
        }
        return helper.Create();
    }

    // role 0: ad hoc (2.4 GHz backbone), 1: AP, 2: station (5 GHz)
    NetDeviceContainer InstallDevices(NodeContainer nodes,
                                      Ptr<YansWifiChannel> channel,
                                      int64_t number,
                                      bool band5,
                                      const std::string& ssid,
                                      int role)
    {
        if (nodes.GetN() == 0)
        {
            return NetDeviceContainer();
        }
        YansWifiPhyHelper phy;
        phy.SetChannel(channel);
        std::ostringstream settings;
        settings << "{" << number << ", 20, " << (band5 ? "BAND_5GHZ" : "BAND_2_4GHZ") << ", 0}";
        phy.Set("ChannelSettings", StringValue(settings.str()));
        double tx = band5 ? p.txPower5 : p.txPower24;
        phy.Set("TxPowerStart", DoubleValue(tx));
        phy.Set("TxPowerEnd", DoubleValue(tx));
        phy.Set("TxPowerLevels", UintegerValue(1));
        phy.Set("RxNoiseFigure", DoubleValue(p.noiseFigure));
        phy.Set("CcaSensitivity", DoubleValue(p.ccaSensitivity));
        phy.Set("RxSensitivity", DoubleValue(p.rxSensitivity));
        WifiHelper wifi;
        wifi.SetStandard(band5 ? WIFI_STANDARD_80211a : WIFI_STANDARD_80211g);
        const std::string& mode = band5 ? p.mode5 : p.mode24;
        wifi.SetRemoteStationManager("ns3::ConstantRateWifiManager",
                                     "DataMode",
                                     StringValue(mode),
                                     "ControlMode",
                                     StringValue(mode),
                                     "NonUnicastMode",
                                     StringValue(mode));
        WifiMacHelper mac;
        if (role == 0)
        {
            mac.SetType("ns3::AdhocWifiMac", "FrameRetryLimit", UintegerValue(p.retryLimit));
        }
        else if (role == 1)
        {
            mac.SetType("ns3::ApWifiMac",
                        "Ssid",
                        SsidValue(Ssid(ssid)),
                        "FrameRetryLimit",
                        UintegerValue(p.retryLimit));
        }
        else
        {
            mac.SetType("ns3::StaWifiMac",
                        "Ssid",
                        SsidValue(Ssid(ssid)),
                        "ActiveProbing",
                        BooleanValue(false),
                        "FrameRetryLimit",
                        UintegerValue(p.retryLimit));
        }
        NetDeviceContainer devices = wifi.Install(phy, mac, nodes);
        for (uint32_t k = 0; k < devices.GetN(); ++k)
        {
            Ptr<WifiNetDevice> d = DynamicCast<WifiNetDevice>(devices.Get(k));
            d->GetMac()->GetTxop()->SetMinCw(p.cwMin);
        }
        return devices;
    }

    static void AddIface(Ptr<Ipv4> ipv4, Ptr<NetDevice> dev, int64_t addr, int64_t mask)
    {
        int32_t ifi = ipv4->AddInterface(dev);
        ipv4->AddAddress(ifi,
                         Ipv4InterfaceAddress(Ipv4Address(static_cast<uint32_t>(addr)),
                                              Ipv4Mask(static_cast<uint32_t>(mask))));
        ipv4->SetMetric(ifi, 1);
        ipv4->SetUp(ifi);
    }

    Ptr<olsr::RoutingProtocol> Olsr(int i)
    {
        Ptr<Ipv4> ipv4 = m_nodes.Get(i)->GetObject<Ipv4>();
        Ptr<Ipv4ListRouting> list = DynamicCast<Ipv4ListRouting>(ipv4->GetRoutingProtocol());
        if (!list)
        {
            return nullptr;
        }
        for (uint32_t k = 0; k < list->GetNRoutingProtocols(); ++k)
        {
            int16_t priority;
            Ptr<olsr::RoutingProtocol> proto =
                DynamicCast<olsr::RoutingProtocol>(list->GetRoutingProtocol(k, priority));
            if (proto)
            {
                return proto;
            }
        }
        return nullptr;
    }

    void DoSend(int src, uint32_t addr, uint32_t size, int64_t msg, int kind)
    {
        if (m_buf.size() < size)
        {
            m_buf.resize(size, 0);
        }
        std::memcpy(m_buf.data(), &msg, sizeof(msg));
        Ptr<Packet> packet = Create<Packet>(m_buf.data(), size);
        int r = m_sock[src]->SendTo(packet, 0, InetSocketAddress(Ipv4Address(addr), p.port));
        if (r < 0)
        {
            m_sendErr[kind]++;
        }
        else
        {
            m_sent[kind]++;
        }
    }

    void OnRecv(Ptr<Socket> socket)
    {
        int dst = m_nodeIndex[socket->GetNode()->GetId()];
        Address from;
        Ptr<Packet> packet;
        int64_t now = Simulator::Now().GetNanoSeconds();
        while ((packet = socket->RecvFrom(from)))
        {
            if (packet->GetSize() < 8)
            {
                m_unexpected++;
                continue;
            }
            int64_t msg;
            packet->CopyData(reinterpret_cast<uint8_t*>(&msg), sizeof(msg));
            auto it = m_expect.find(Key{msg, dst});
            if (it == m_expect.end())
            {
                m_unexpected++; // not an intended receiver, or a duplicate
                continue;
            }
            Ipv4PacketInfoTag info;
            int hop = -1;
            double rss = std::nan("");
            if (packet->PeekPacketTag(info))
            {
                auto c = m_devCtx.find({dst, static_cast<int>(info.GetRecvIf())});
                if (c != m_devCtx.end() && c->second->lastNs == now && c->second->lastHop >= 0)
                {
                    hop = c->second->lastHop;
                    rss = c->second->lastRss;
                }
            }
            if (hop < 0)
            {
                m_fallback++;
            }
            m_rxMsg.push_back(msg);
            m_rxDst.push_back(dst);
            m_rxT.push_back(now);
            m_rxHop.push_back(hop);
            m_rxRss.push_back(rss);
            m_rxSrc.push_back(it->second.src);
            m_received[KindIndex(it->second.kind)]++;
            m_expect.erase(it);
        }
    }

    static void Sniff(DevCtx* ctx,
                      Ptr<const Packet> packet,
                      uint16_t /*channelFreqMhz*/,
                      WifiTxVector /*txVector*/,
                      MpduInfo /*aMpdu*/,
                      SignalNoiseDbm signalNoise,
                      uint16_t /*staId*/)
    {
        WifiMacHeader hdr;
        if (packet->GetSize() < 24 || packet->PeekHeader(hdr) == 0 || !hdr.IsData())
        {
            return;
        }
        auto it = ctx->net->m_mac.find(hdr.GetAddr2());
        ctx->lastNs = Simulator::Now().GetNanoSeconds();
        ctx->lastHop = it == ctx->net->m_mac.end() ? -1 : it->second;
        ctx->lastRss = signalNoise.signal;
    }

    void OnMacDrop(WifiMacDropReason reason, Ptr<const WifiMpdu> /*mpdu*/)
    {
        static const char* names[] = {"failed_enqueue",
                                      "expired_lifetime",
                                      "reached_retry_limit",
                                      "qos_old_packet"};
        int r = static_cast<int>(reason);
        m_macDrops[(r >= 0 && r < 4) ? names[r] : std::to_string(r)]++;
    }

    void OnIpDrop(const Ipv4Header& /*header*/,
                  Ptr<const Packet> /*packet*/,
                  Ipv4L3Protocol::DropReason reason,
                  Ptr<Ipv4> /*ipv4*/,
                  uint32_t /*interface*/)
    {
        static const char* names[] = {"",
                                      "ttl_expired",
                                      "no_route",
                                      "bad_checksum",
                                      "interface_down",
                                      "route_error",
                                      "fragment_timeout",
                                      "duplicate"};
        int r = static_cast<int>(reason);
        m_ipDrops[(r >= 1 && r < 8) ? names[r] : std::to_string(r)]++;
    }

    static void OnPhyTx(int64_t* count, Ptr<const Packet> /*packet*/, double /*txPowerW*/)
    {
        (*count)++;
    }

    void OnArpDrop(Ptr<const Packet> /*packet*/)
    {
        m_arpDrops++;
    }

    void OnOlsrTx(const olsr::PacketHeader& header, const olsr::MessageList& messages)
    {
        m_olsrPackets++;
        m_olsrBytes += header.GetPacketLength();
        m_olsrMessages += static_cast<int64_t>(messages.size());
    }

    void Expire(int64_t beforeNs)
    {
        while (!m_expiry.empty() && m_expiry.front().first < beforeNs)
        {
            auto it = m_expect.find(m_expiry.front().second);
            if (it != m_expect.end() && it->second.tSent == m_expiry.front().first)
            {
                m_lost[KindIndex(it->second.kind)]++;
                m_expect.erase(it);
            }
            m_expiry.pop_front();
        }
    }
};

inline Net*
NewNet()
{
    return new Net();
}

// Destroys the simulation (events, nodes, channels), then the helper.
inline void
DeleteNet(Net* net)
{
    Simulator::Destroy();
    delete net;
}

} // namespace simfc_ns3
