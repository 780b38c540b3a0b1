package org.semgpbd.sunrise.sim;

import java.io.PrintStream;
import java.net.InetAddress;

import org.semgpbd.sunrise.ProtocolServer;
import org.semgpbd.sunrise.Wire;

/**
 * The Sunrise protocol server with the simulated robot, for tests and a look at the protocol
 * without a cabinet:
 * {@code java -cp build/classes org.semgpbd.sunrise.sim.SimMain [--port 30001] [--hand-guiding-s 5] [--events]}.
 * Prints {@code semgpbd-sunrise listening on 127.0.0.1:PORT} once it accepts clients; with
 * {@code --events} one line per command, written before its reply goes out:
 * {@code EV<TAB>name<TAB>reply<TAB>mode<TAB>values_<TAB>tool x_y_z_a_b_c_<TAB>q1_…_q7_}.
 * Ends on {@code end} from the client or when stdin closes.
 */
public final class SimMain {
    private SimMain() {
    }

    public static void main(String[] args) throws Exception {
        int port = ProtocolServer.DEFAULT_PORT;
        double hg = 5.0;
        boolean events = false;
        String host = "127.0.0.1";
        for (int i = 0; i < args.length; i++) {
            if (args[i].equals("--port") && i + 1 < args.length) {
                port = Integer.parseInt(args[++i]);
            } else if (args[i].equals("--hand-guiding-s") && i + 1 < args.length) {
                hg = Double.parseDouble(args[++i]);
            } else if (args[i].equals("--host") && i + 1 < args.length) {
                host = args[++i];
            } else if (args[i].equals("--events")) {
                events = true;
            } else {
                System.err.println("usage: SimMain [--port N] [--host ADDR] [--hand-guiding-s S] [--events]");
                System.exit(2);
            }
        }
        final SimRobot robot = new SimRobot(hg);
        final PrintStream out = System.out;
        ProtocolServer.Listener listener = !events ? null : new ProtocolServer.Listener() {
            public void command(String name, double[] values, String reply, ProtocolServer.Mode mode) {
                String kind = reply.isEmpty() || Character.isDigit(reply.charAt(0)) || reply.charAt(0) == '-'
                        ? (reply.isEmpty() ? "none" : "numbers") : reply;
                synchronized (out) {
                    out.println("EV\t" + name + "\t" + kind + "\t" + mode + "\t" + Wire.numbers(values) + "\t"
                            + Wire.numbers(robot.toolPose()) + "\t" + Wire.numbers(robot.jointPositions()));
                    out.flush();
                }
            }
        };
        final ProtocolServer server = new ProtocolServer(robot, port, InetAddress.getByName(host), listener);
        int p = server.start();
        out.println("semgpbd-sunrise listening on " + host + ":" + p);
        out.flush();
        Thread stdin = new Thread(new Runnable() {
            public void run() {
                try {
                    while (System.in.read() >= 0) {
                        // a parent process keeps it open while it wants the server
                    }
                } catch (java.io.IOException e) {
                    // closed
                }
                server.stop();
            }
        }, "semgpbd-sunrise-stdin");
        stdin.setDaemon(true);
        stdin.start();
        server.runMainLoop();
    }
}
